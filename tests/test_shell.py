"""protocol/shell.py: holding the CPUs' wake-up latency (Linux's PM QoS file), and
going on without it where it cannot be had."""
import logging
import sys

import pytest

from protocol.shell import hold_cpu_latency

pytestmark = pytest.mark.unit


def test_the_latency_is_written_as_a_32_bit_integer_and_held_while_open(tmp_path):
    qos = tmp_path / "cpu_dma_latency"
    held = hold_cpu_latency(20, qos)
    assert held is not None and not held.closed
    held.close()
    assert int.from_bytes(qos.read_bytes(), sys.byteorder, signed=True) == 20 and len(qos.read_bytes()) == 4


def test_without_the_file_it_says_so_and_goes_on(tmp_path, caplog):
    with caplog.at_level(logging.WARNING):
        assert hold_cpu_latency(0, tmp_path / "no" / "such") is None
    assert "CPU wake-up latency not held" in caplog.text and "No such file" in caplog.text
