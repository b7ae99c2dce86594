"""The agent side of pegsim's lockstep tick, in Python, over iceoryx2 (docs/protocol.md).

    from pegsim_agent import Agent

    with Agent.from_environment() as agent:          # PEGSIM_RUN_ID, PEGSIM_ROLE, ...
        for obs in agent.observations():              # observation k, in order; ends on game over
            agent.command(left, right)                # command k (memory echoed by default)

What the loop does for you, as pegsim's own agents do (`transport/src/agent.rs`):
- opens the node `pegsim-<run>-<role>` with pegsim's iceoryx2 settings (no automatic removal of
  other processes' dead nodes) and the services of its role, and nothing else;
- says hello (a command with tick HELLO_TICK) every 50 ms until the first observation comes;
- waits on its wake-up event with a deadline, drains the observation service, hands out the
  newest observation of a tick it has not answered (a restarted world may send the tick in
  flight again: it is answered again);
- fills in the protocol fields of each command (version, agent, tick, the benchmark stamps)
  and echoes the memory block unless you give one;
- a pursuer also sends its team message each tick (the coordinator waits for it);
- ends cleanly on game over, on SIGINT/SIGTERM (through iceoryx2's node wait), when the
  launcher that started it is gone, or when no observation comes for `idle_s`.
"""

import ctypes
import os
import sys
import time

import iceoryx2 as iox2

from .messages import (
    HELLO_TICK,
    PROTOCOL_VERSION,
    Observation,
    TeamMessage,
    TeamState,
    WheelCommand,
)

EVENT_DATA = 1
# The last event id pegsim uses ("the game is over", to the coordinator).
EVENT_GAME_OVER = 2
HELLO_EVERY_S = 0.05
# A guard against a lost wake-up, not what moves the game: every wait ends on the world's
# notification; this bounds how long a lost one costs.
POLL_S = 0.01

# Roles as the launcher names them -> (robot index, node/service role).
ROLES = {
    "evader": (0, "evader"),
    "pursuer1": (1, "p1"),
    "pursuer2": (2, "p2"),
    "pursuer3": (3, "p3"),
}


class ProtocolError(RuntimeError):
    """The run speaks another protocol than this package (version, sizes)."""


class DuplicateRole(RuntimeError):
    """Another live process already plays this role of the run (its pid in `pid`): a role is
    played by one process at a time (docs/protocol.md, "Who writes each service")."""

    def __init__(self, node_name, pid):
        super().__init__(
            f"{node_name} is already played by the live process {pid}; refusing to start a second one"
        )
        self.pid = pid


def limits(name):
    """(publishers, subscribers) the service `name` of a run admits: the writers of its role and
    its readers, as pegsim's own processes create it (`Limits::of` in transport/src/services.rs)."""
    parts = name.split("/", 2)
    what = parts[2] if len(parts) == 3 and parts[0] == "pegsim" else ""
    if what == "truth":
        return 1, 8
    if what == "team/up":
        return 3, 2
    if what == "team/down":
        return 1, 4
    if what.startswith(("obs/", "cmd/", "sensor/")):
        return 1, 1
    return 4, 8


def _live_namesakes(node_name, config, own_id=None):
    """The pids of the live nodes named `node_name` (other than `own_id`)."""
    pids = []
    for state in iox2.Node.list(iox2.ServiceType.Ipc, config):
        if not isinstance(state, iox2.NodeState.Alive):
            continue
        view = state._0
        details = view.details
        if details is None or details.name.as_str() != node_name:
            continue
        node_id = view.id
        if own_id is not None and node_id.value == own_id.value:
            continue
        pids.append(node_id.pid(iox2.ServiceType.Ipc))
    return pids


#: The environment variable naming the iceoryx2 domain (iceoryx2's prefix) of a run, as for
#: pegsim's own processes (transport/src/nodes.rs, ``DOMAIN_ENV``): unset or empty, iceoryx2's
#: default domain.
DOMAIN_ENV = "PEGSIM_IOX2_DOMAIN"


def _domain_prefix(value):
    """The iceoryx2 prefix of the domain ``value`` names, checked as pegsim checks it."""
    if not value:
        return None
    ok = all(c.isascii() and (c.isalnum() or c in "_-") for c in value)
    if not ok or len(value) > 64:
        raise ValueError(
            f"{DOMAIN_ENV}={value!r}: must be 1 to 64 ASCII letters, digits, '_' or '-'"
        )
    return value


def pegsim_config():
    """pegsim's iceoryx2 configuration: iceoryx2's defaults in the domain ``PEGSIM_IOX2_DOMAIN``
    names (the launcher passes it on; unset: iceoryx2's default domain), except that nobody
    removes every dead node of the domain on creation, destruction or open (pegsim removes dead
    nodes on purpose, per run; see transport/src/nodes.rs)."""
    config = iox2.config.default()
    prefix = _domain_prefix(os.environ.get(DOMAIN_ENV, ""))
    if prefix is not None:
        config.global_cfg.prefix = iox2.FileName.new(prefix)
    config.global_cfg.node.cleanup_dead_nodes_on_creation = False
    config.global_cfg.node.cleanup_dead_nodes_on_destruction = False
    config.global_cfg.service.cleanup_dead_nodes_on_open = False
    return config


def _remove_dead_predecessor(node_name, config):
    """A process that replaces a killed one removes what its dead predecessor (same node name)
    left in iceoryx2, and nothing else: other runs' and other roles' dead nodes are their own
    supervisors' to see and report (as pegsim's own processes do, transport::open_node)."""
    for state in iox2.Node.list(iox2.ServiceType.Ipc, config):
        if not isinstance(state, iox2.NodeState.Dead):
            continue
        details = state._0.details
        if details is not None and details.name.as_str() == node_name:
            state._0.try_remove_stale_resources()


def _now_ns():
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


class Agent:
    """One agent of a live run. Use as a context manager, or call `close()`."""

    def __init__(self, run_id, role, deadline_ms=5000, idle_s=None):
        if role not in ROLES:
            raise ValueError(f"role must be one of {sorted(ROLES)}, got {role!r}")
        expected = os.environ.get("PEGSIM_PROTOCOL_VERSION")
        if expected is not None and int(expected) != PROTOCOL_VERSION:
            raise ProtocolError(
                f"this run speaks protocol version {expected}, pegsim_agent speaks "
                f"{PROTOCOL_VERSION}: install the pegsim_agent of the same pegsim build"
            )
        self.run_id = run_id
        self.role = role
        self.index, self.node_role = ROLES[role]
        self.pursuer = self.index != 0
        self.deadline_ms = deadline_ms
        self.idle_s = idle_s if idle_s is not None else max(30.0, 4 * deadline_ms / 1000)
        self.exit_reason = None
        self._parent = os.getppid()
        self._obs = None
        self._answered_tick = None
        self._closed = False
        prefix = f"pegsim/{run_id}"
        node_name = f"pegsim-{run_id}-{self.node_role}"
        config = pegsim_config()
        live = _live_namesakes(node_name, config)
        if live:
            raise DuplicateRole(node_name, live[0])
        _remove_dead_predecessor(node_name, config)
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(node_name))
            .config(config)
            .signal_handling_mode(iox2.SignalHandlingMode.HandleTerminationRequests)
            .create(iox2.ServiceType.Ipc)
        )
        # Again now that this node exists: of two started at once, neither goes on unnoticed.
        live = _live_namesakes(node_name, config, self.node.id)
        if live:
            self.node = None
            raise DuplicateRole(node_name, live[0])
        self._obs_in = self._pubsub(f"{prefix}/obs/{self.node_role}", Observation).subscriber_builder().create()
        self._cmd_out = self._pubsub(f"{prefix}/cmd/{self.node_role}", WheelCommand).publisher_builder().create()
        self._wake_world = self._event(f"{prefix}/wake/world").notifier_builder().create()
        if self.pursuer:
            self._team_up = self._pubsub(f"{prefix}/team/up", TeamMessage).publisher_builder().create()
            self._team_down = self._pubsub(f"{prefix}/team/down", TeamState).subscriber_builder().create()
            self._wake_coordinator = self._event(f"{prefix}/wake/coordinator").notifier_builder().create()
        self._wake = self._event(f"{prefix}/wake/{self.node_role}").listener_builder().create()

    @classmethod
    def from_environment(cls, **kwargs):
        """The agent `pegsim run --agent ROLE=COMMAND` started: run id, role and deadline from
        the PEGSIM_* variables the launcher sets."""
        try:
            run_id = os.environ["PEGSIM_RUN_ID"]
            role = os.environ["PEGSIM_ROLE"]
        except KeyError as missing:
            raise RuntimeError(
                f"{missing} is not set: start this agent with pegsim run --agent ROLE=COMMAND, "
                "or pass run_id and role to Agent(...)"
            ) from None
        deadline_ms = int(os.environ.get("PEGSIM_DEADLINE_MS", "5000"))
        return cls(run_id, role, deadline_ms=deadline_ms, **kwargs)

    # -- services, with the settings pegsim's own processes use (transport/src/lib.rs) --

    def _pubsub(self, name, payload):
        publishers, subscribers = limits(name)
        return (
            self.node.service_builder(iox2.ServiceName.new(name))
            .publish_subscribe(payload)
            .max_publishers(publishers)
            .max_subscribers(subscribers)
            .max_nodes(16)
            .history_size(0)
            .subscriber_max_buffer_size(8)
            .enable_safe_overflow(True)
            .open_or_create()
        )

    def _event(self, name):
        return (
            self.node.service_builder(iox2.ServiceName.new(name))
            .event()
            # Ids end at game over (2): each drain swaps every id's counter (docs/protocol.md).
            .event_id_max_value(EVENT_GAME_OVER)
            .max_notifiers(8)
            .max_listeners(4)
            .max_nodes(16)
            .open_or_create()
        )

    # -- the loop --

    def _send_hello(self):
        hello = WheelCommand(version=PROTOCOL_VERSION, agent=self.index, tick=HELLO_TICK)
        self._cmd_out.send_copy(hello)
        self._wake_world.notify_with_custom_event_id(iox2.EventId.new(EVENT_DATA))
        if self.pursuer:
            msg = TeamMessage(version=PROTOCOL_VERSION, from_=self.index, tick=HELLO_TICK)
            self._team_up.send_copy(msg)
            self._wake_coordinator.notify_with_custom_event_id(iox2.EventId.new(EVENT_DATA))

    def _drain(self):
        """Take every observation waiting; keep the newest one that is to be answered."""
        while True:
            sample = self._obs_in.receive()
            if sample is None:
                break
            obs = Observation.from_buffer_copy(sample.payload().contents)
            sample.delete()
            if obs.version != PROTOCOL_VERSION:
                raise ProtocolError(
                    f"observation of protocol version {obs.version}; pegsim_agent speaks "
                    f"{PROTOCOL_VERSION}"
                )
            fresh = self._answered_tick is None or obs.tick >= self._answered_tick
            if fresh or obs.game_over == 1:
                self._obs = (obs, _now_ns())
        if self.pursuer:
            while True:
                sample = self._team_down.receive()
                if sample is None:
                    break
                sample.delete()

    def _stopped(self):
        """SIGINT/SIGTERM (iceoryx2 turns them into a wait failure), or the launcher gone."""
        try:
            self.node.wait(iox2.Duration.from_millis(0))
        except iox2.NodeWaitFailure:
            self.exit_reason = "terminated"
            return True
        if os.getppid() != self._parent:
            self.exit_reason = "orphaned"
            return True
        return False

    def observations(self):
        """Observation k of every tick until the game ends (or the agent is stopped). Answer each
        with `command(...)` before asking for the next."""
        greeted = False
        last_hello = None
        idle_until = time.monotonic() + self.idle_s
        while True:
            if self._stopped():
                return
            if not greeted and (last_hello is None or time.monotonic() - last_hello >= HELLO_EVERY_S):
                last_hello = time.monotonic()
                self._send_hello()
            if self._wake.timed_wait(iox2.Duration.from_secs_f64(POLL_S)):
                # Drain until nothing is left: one drain can leave iceoryx2's event flag
                # "notified" with nothing to wake on (docs/bench-notes.md, "Lost wake-ups").
                while self._wake.try_wait():
                    pass
            self._drain()
            if self._obs is None:
                if time.monotonic() > idle_until:
                    self.exit_reason = "idle"
                    return
                continue
            greeted = True
            obs, received_ns = self._obs
            self._obs = None
            if obs.game_over == 1:
                self.exit_reason = "game over"
                return
            self._current = (obs, received_ns)
            yield obs
            idle_until = time.monotonic() + self.idle_s

    def command(self, left, right, memory=None, team_payload=None, phase=0, role=0):
        """Command for the observation last handed out: wheel speeds in m/s (the world clamps
        them to the top speed and refuses NaN). `memory` (up to 1024 bytes) comes back in the
        next observation; by default the one received is echoed. A pursuer's team message
        carries `team_payload` (up to 768 bytes) to the other pursuers."""
        obs, received_ns = self._current
        cmd = WheelCommand(
            version=PROTOCOL_VERSION,
            agent=self.index,
            phase=phase,
            role=role,
            tick=obs.tick,
            left=float(left),
            right=float(right),
        )
        block = bytes(obs.memory) if memory is None else bytes(memory)
        if len(block) > ctypes.sizeof(cmd.memory):
            raise ValueError(f"memory is {len(block)} bytes, at most {ctypes.sizeof(cmd.memory)}")
        ctypes.memmove(cmd.memory, block, len(block))
        if self.pursuer:
            msg = TeamMessage(version=PROTOCOL_VERSION, from_=self.index, tick=obs.tick, pose=obs.pose)
            payload = bytes(team_payload or b"")
            if len(payload) > ctypes.sizeof(msg.payload):
                raise ValueError(f"team payload is {len(payload)} bytes, at most {ctypes.sizeof(msg.payload)}")
            ctypes.memmove(msg.payload, payload, len(payload))
            # The team message goes before the command (docs/protocol.md, "One tick"): once the
            # command is in, the world moves on, and a pursuer restarted after that could never
            # send its team message of this tick again.
            msg.sent_ns = _now_ns()
            self._team_up.send_copy(msg)
            self._wake_coordinator.notify_with_custom_event_id(iox2.EventId.new(EVENT_DATA))
        cmd.obs_received_ns = received_ns
        cmd.sensor_done_ns = received_ns
        cmd.cpu_ns = time.clock_gettime_ns(time.CLOCK_PROCESS_CPUTIME_ID)
        cmd.sent_ns = _now_ns()
        self._cmd_out.send_copy(cmd)
        self._wake_world.notify_with_custom_event_id(iox2.EventId.new(EVENT_DATA))
        self._answered_tick = obs.tick

    def close(self):
        if not self._closed:
            self._closed = True
            for port in ("_wake", "_obs_in", "_cmd_out", "_wake_world", "_team_up", "_team_down", "_wake_coordinator"):
                p = getattr(self, port, None)
                if p is not None:
                    p.delete()
            # The node goes with its last reference (it has no delete()).
            self.node = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def run(decide):
    """Play the role named in the environment (`pegsim run --agent`) with `decide(obs) ->
    (left, right)` until the game ends, then say why on stderr; exit 2, as pegsim's own
    processes do, when another live process already plays the role."""
    role = os.environ.get("PEGSIM_ROLE", "agent")
    try:
        with Agent.from_environment() as agent:
            for obs in agent.observations():
                agent.command(*decide(obs))
            print(f"{agent.role}: {agent.exit_reason}", file=sys.stderr, flush=True)
    except DuplicateRole as refused:
        print(f"{role}: {refused}", file=sys.stderr)
        sys.exit(2)
