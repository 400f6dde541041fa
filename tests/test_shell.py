"""protocol/shell.py: holding the CPUs' wake-up latency (Linux's PM QoS file), the
control loop's real-time class, and going on without them where they cannot be had."""
import argparse
import logging
import os
import sys
import threading

import pytest

from protocol.shell import hold_cpu_latency, rt_priority, run_thread_real_time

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


def _in_a_thread(fn):
    """fn() on a new thread (so the test's own thread keeps its class)."""
    out = {}
    t = threading.Thread(target=lambda: out.setdefault("v", fn()))
    t.start()
    t.join(5.0)
    return out["v"]


def _real_time_then_a_child_thread():
    granted = run_thread_real_time(7)
    mine = os.sched_getscheduler(0) & ~os.SCHED_RESET_ON_FORK, os.sched_getparam(0).sched_priority
    child = _in_a_thread(lambda: os.sched_getscheduler(0))
    return granted, mine, child


@pytest.mark.skipif(os.geteuid() != 0, reason="the real-time class needs root or CAP_SYS_NICE")
def test_the_calling_thread_alone_goes_real_time_and_what_it_starts_does_not():
    granted, mine, child = _in_a_thread(_real_time_then_a_child_thread)
    assert granted and mine == (os.SCHED_FIFO, 7)
    assert child == os.SCHED_OTHER, "a thread it starts begins in the ordinary class"
    assert os.sched_getscheduler(0) == os.SCHED_OTHER, "the other threads are untouched"


def test_without_the_privilege_it_says_so_and_goes_on(monkeypatch, caplog):
    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")
    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with caplog.at_level(logging.WARNING):
        assert run_thread_real_time(20) is False
    assert "real-time priority 20 not granted: Operation not permitted" in caplog.text


@pytest.mark.parametrize("text", ["100", "-3", "high"])
def test_a_priority_outside_0_to_99_is_a_clear_error(text):
    with pytest.raises(argparse.ArgumentTypeError, match="1..99"):
        rt_priority(text)
    if text.lstrip("-").isdigit():
        with pytest.raises(ValueError, match="1..99"):
            run_thread_real_time(int(text))


def test_0_is_the_ordinary_class_for_the_option_and_no_priority_for_the_thread():
    assert rt_priority("99") == 99 and rt_priority("0") == 0, "0: the ordinary class"
    with pytest.raises(ValueError, match="1..99"):
        run_thread_real_time(0)


def test_the_control_loop_is_real_time_by_default_at_real_time_and_ordinary_in_lockstep():
    from uav_agent.cli import CONTROL_RT_PRIORITY, build_parser, control_priority
    parse = build_parser().parse_args
    assert control_priority(parse(["--id", "1", "--role", "leader"])) == CONTROL_RT_PRIORITY == 20
    assert control_priority(parse(["--id", "1", "--role", "leader", "--lockstep"])) == 0
    assert control_priority(parse(["--id", "1", "--role", "leader", "--rt-priority", "0"])) == 0
    assert control_priority(parse(["--id", "1", "--role", "leader", "--lockstep", "--rt-priority", "5"])) == 5
