"""Reports: the run judged from ground truth, its figures and the exports for other tools."""
