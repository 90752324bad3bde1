"""In-process closed loop: the plant (`sitl`) and the controller (`flightstack.control`) wired
together in one process, in simulated time, with no sockets. Tests, `scripts/paper`,
`scripts/bench` and batch studies use `closedloop.runner.run`.

This is the only package that imports both sides; neither side imports it.
"""
