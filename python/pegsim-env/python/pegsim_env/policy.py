"""A small numpy MLP policy for a robot: features of its own observation in, wheel speeds out.

One definition for both places a policy plays: in the env (the training example,
examples/python/train_evader.py) and as a robot process (examples/python/policy_evader.py,
through `pegsim_agent`): both hand `act` the flat observation of layout.py, so the same
parameters give the same numbers, and the same game (the suite checks the trajectory hash).

Features (32, in the robot's own frame, lengths in units of the sensing range D):
the 16 range beams (1 where a beam sees no wall within D), each of the 3 seen-robot slots as
(present, forward, left), the gate's visible part as (visible, its two ends forward, left), and
the wheel speeds over v_max. Out: tanh(W2 tanh(W1 x + b1) + b2) * v_max = (left, right).
"""

import numpy as np

from .layout import SLICES

N_FEATURES = 32


def features(flat):
    """The feature vector(s) of flat observation(s): [..., LEN] -> [..., 32]."""
    flat = np.asarray(flat, dtype=np.float64)
    pose = flat[..., SLICES["pose"]]
    params = flat[..., SLICES["params"]]
    d = params[..., 3:4]
    vmax = params[..., 2:3]
    c, s = np.cos(pose[..., 2:3]), np.sin(pose[..., 2:3])

    def local(px, py):
        dx, dy = px - pose[..., 0:1], py - pose[..., 1:2]
        return (c * dx + s * dy) / d, (-s * dx + c * dy) / d

    beams = flat[..., SLICES["beams"]]
    beams = np.where(beams < 0.0, 1.0, beams / d)
    robots = flat[..., SLICES["robots"]].reshape(flat.shape[:-1] + (3, 5))
    present = robots[..., 0]
    fx, fy = local(robots[..., 2], robots[..., 3])
    seen = np.stack([present, fx * present, fy * present], axis=-1).reshape(flat.shape[:-1] + (9,))
    gate = flat[..., SLICES["gate_seen"]]
    visible = flat[..., SLICES["gate_visible"]]
    ax, ay = local(gate[..., 0:1], gate[..., 1:2])
    bx, by = local(gate[..., 2:3], gate[..., 3:4])
    gate_f = np.concatenate([visible, ax * visible, ay * visible, bx * visible, by * visible], axis=-1)
    wheels = flat[..., SLICES["wheels"]] / vmax
    return np.concatenate([beams, seen, gate_f, wheels], axis=-1)


class MLP:
    """One hidden layer of `hidden` tanh units; its parameters are one flat vector (what an
    evolution strategy searches)."""

    def __init__(self, hidden=16):
        self.hidden = hidden
        self.shapes = [(N_FEATURES, hidden), (hidden,), (hidden, 2), (2,)]
        self.size = sum(int(np.prod(s)) for s in self.shapes)

    def unpack(self, theta):
        """(W1, b1, W2, b2) of parameter vector(s) theta [..., size]."""
        out, at = [], 0
        for shape in self.shapes:
            n = int(np.prod(shape))
            out.append(theta[..., at : at + n].reshape(theta.shape[:-1] + shape))
            at += n
        return out

    def act(self, theta, flat):
        """(left, right) in m/s for one observation: theta [size], flat [LEN]."""
        w1, b1, w2, b2 = self.unpack(np.asarray(theta, dtype=np.float64))
        x = features(flat)
        h = np.tanh(x @ w1 + b1)
        y = np.tanh(h @ w2 + b2)
        vmax = flat[SLICES["params"]][2]
        return float(y[0] * vmax), float(y[1] * vmax)

    def act_population(self, thetas, flats):
        """Wheel speeds [P, G, 2] for P parameter vectors [P, size], each on its G
        observations [P, G, LEN] (training; `act` is the one-observation form)."""
        w1, b1, w2, b2 = self.unpack(np.asarray(thetas, dtype=np.float64))
        x = features(flats)
        h = np.tanh(np.einsum("pgf,pfh->pgh", x, w1) + b1[:, None, :])
        y = np.tanh(np.einsum("pgh,pho->pgo", h, w2) + b2[:, None, :])
        vmax = flats[..., SLICES["params"]][..., 2:3]
        return y * vmax


def save(path, theta, hidden, **meta):
    """Write a policy file (numpy .npz): the parameters, the hidden size, and `meta`."""
    np.savez(path, theta=np.asarray(theta, dtype=np.float64), hidden=hidden, **meta)


def load(path):
    """(MLP, theta) of a policy file."""
    with np.load(path) as f:
        mlp = MLP(int(f["hidden"]))
        theta = np.array(f["theta"], dtype=np.float64)
    if theta.shape != (mlp.size,):
        raise ValueError(f"{path}: {theta.shape[0]} parameters, the MLP has {mlp.size}")
    return mlp, theta
