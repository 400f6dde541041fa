"""The mission executor's phases and every transition between them, in one table.

Each entry is a phase, the phases it may go to and what takes it there. The executor
(:mod:`.executor`) has one handler per phase and checks each change of phase against
this table; docs/architecture.md draws it (:func:`mermaid`, kept equal by a test).
"""
from __future__ import annotations

from protocol.messages import Phase

FAILSAFE_WHY = "battery critical"      # from any phase but landing: the autopilot takes over
ALONE_WHY = "battery short, mate lost: return alone"    # the agent hands the vehicle to the autopilot's return

_ON_POSE = {Phase.PAUSED: "pause", Phase.LANDING: "abort; complete (land)", Phase.DONE: "complete (hold)",
            Phase.RETURNING: "sortie's end; battery low", Phase.FAILSAFE: f"{FAILSAFE_WHY}; {ALONE_WHY}"}

TRANSITIONS: dict[Phase, dict[Phase, str]] = {
    Phase.PLANNED: {Phase.TAKEOFF: "start", Phase.LANDING: "abort", Phase.DONE: "resumed: all captured"},
    Phase.TAKEOFF: {Phase.TRANSIT: "airborne, offboard", Phase.PAUSED: "pause", Phase.LANDING: "abort"},
    Phase.TRANSIT: {Phase.HOLDING: "near its pose",
                    Phase.CAPTURING: "capture ordered (a pass at speed: as the leg begins)", **_ON_POSE},
    Phase.HOLDING: {Phase.TRANSIT: "off its pose", Phase.CAPTURING: "held: capture ordered", **_ON_POSE},
    Phase.CAPTURING: {Phase.TRANSIT: "captured: next leg; a pass missed",
                      Phase.HOLDING: "order not taken; mate lost before the instant", **_ON_POSE},
    Phase.PAUSED: {Phase.TAKEOFF: "resume", Phase.TRANSIT: "resume", Phase.HOLDING: "resume",
                   Phase.CAPTURING: "resume", Phase.RETURNING: "resume", Phase.LANDING: "abort"},
    Phase.RETURNING: {Phase.LANDING: "home", Phase.PAUSED: "pause", Phase.DONE: "leader done (hold)"},
    Phase.LANDING: {Phase.DONE: "down: complete", Phase.ABORTED: "down after an abort",
                    Phase.LANDED: "down: constellations left"},
    Phase.FAILSAFE: {Phase.LANDED: "down: constellations left", Phase.DONE: "down: complete",
                     Phase.ABORTED: "down after an abort", Phase.LANDING: "abort"},
    Phase.LANDED: {Phase.TAKEOFF: "start (batteries swapped)", Phase.LANDING: "abort"},
    Phase.DONE: {},
    Phase.ABORTED: {},
    Phase.IDLE: {},
}
for _phase, _next in TRANSITIONS.items():
    if _phase not in (Phase.LANDING, Phase.FAILSAFE, Phase.IDLE):
        _next.setdefault(Phase.FAILSAFE, FAILSAFE_WHY)


def allowed(old: Phase, new: Phase) -> bool:
    """Whether the table has ``old`` -> ``new`` (staying is always allowed)."""
    return old == new or new in TRANSITIONS[old]


def mermaid() -> str:
    """The table as a mermaid state diagram; the battery failsafe, which every phase in
    the air has, drawn once as a note."""
    lines = ["stateDiagram-v2", "    [*] --> planned: plan accepted"]
    for old, nexts in TRANSITIONS.items():
        for new, why in nexts.items():
            if new != Phase.FAILSAFE:
                lines.append(f"    {old.value} --> {new.value}: {why}")
    lines += ["    done --> [*]", "    aborted --> [*]",
              f"    note right of failsafe: from every phase but landing ({FAILSAFE_WHY}); "
              f"from transit, holding, capturing also {ALONE_WHY}"]
    return "\n".join(lines)
