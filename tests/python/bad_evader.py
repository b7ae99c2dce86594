"""A misbehaving evader for tests/python_agent.rs: it first tries to open its command service
with a payload of the wrong size (iceoryx2 must refuse it), then plays the example evader but
sends, before each right command, one for a tick that does not exist. The world must refuse the
wrong ones and play the same game as with the well-behaved evader.

With `--wrong-version` it instead says hello in another protocol version (one above pegsim's)
until it is stopped: the world must end the run at once, naming the role and both versions
(tests/writers.rs)."""

import ctypes
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "examples", "python"))

import evader  # noqa: E402
from pegsim_agent import Agent, WheelCommand  # noqa: E402


class Short(ctypes.Structure):
    """The command's type name with a layout of 16 bytes instead of 1096."""

    _fields_ = [("version", ctypes.c_uint32), ("tick", ctypes.c_uint64)]

    @staticmethod
    def type_name():
        return "pegsim::WheelCommand"


def say_hello_in_another_version(agent):
    """Hello, every 50 ms, as an agent of the next protocol version would say it."""
    import iceoryx2 as iox2
    from pegsim_agent import HELLO_TICK, PROTOCOL_VERSION

    hello = WheelCommand(version=PROTOCOL_VERSION + 1, agent=agent.index, tick=HELLO_TICK)
    while not agent._stopped():
        agent._cmd_out.send_copy(hello)
        agent._wake_world.notify_with_custom_event_id(iox2.EventId.new(1))
        agent._wake.timed_wait(iox2.Duration.from_millis(50))
    print(f"bad_evader: {agent.exit_reason}", file=sys.stderr)


def main():
    if "--wrong-version" in sys.argv:
        with Agent.from_environment() as agent:
            say_hello_in_another_version(agent)
        return
    with Agent.from_environment() as agent:
        name = f"pegsim/{agent.run_id}/cmd/{agent.node_role}"
        try:
            agent._pubsub(name, Short)
            print("bad_evader: a wrong-size command service was ACCEPTED", file=sys.stderr)
            sys.exit(3)
        except Exception as refused:  # iceoryx2 raises its open error
            print(f"bad_evader: wrong-size payload refused: {refused!r}", file=sys.stderr)
        for obs in agent.observations():
            left, right = evader.decide(obs)
            bogus = WheelCommand(version=obs.version, agent=0, tick=obs.tick + 1000)
            bogus.left, bogus.right = -left, -right
            agent._cmd_out.send_copy(bogus)
            agent.command(left, right)
        print(f"bad_evader: {agent.exit_reason}", file=sys.stderr)


if __name__ == "__main__":
    main()
