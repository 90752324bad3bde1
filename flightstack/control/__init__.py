"""Pure control math: LESO, tracking differentiator, LADRC, outer SMC, adaptive gains, attitude
reference, mixer, PID baseline, and the named cascades that assemble them.

Nothing here reads a clock, does I/O or logs. Everything is a step object with `update(...)`,
`reset(...)` and a snapshot for telemetry, in scalar float arithmetic (numpy's per-call overhead
dominates at 500 Hz for 3-vectors; see scripts/bench).
"""
