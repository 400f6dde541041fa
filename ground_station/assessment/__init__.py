"""Assessment: what the mission's images make of the scene, judged against the truth."""
