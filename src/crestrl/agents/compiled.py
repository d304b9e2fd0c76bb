"""Compiled DDPG learner: the backend ``DDPGConfig.backend = "numba"``.

The torch code of :class:`crestrl.agents.ddpg.DDPG` is the reference. This module does the same
arithmetic -- one whole update (critic step, actor step, both Adam steps, soft target updates)
in one numba call, and the actor's forward pass for acting -- on float32 buffers. At batch 64 a
torch update is about a hundred small ops and autograd nodes of several microseconds each, while
its arithmetic is only ~22 MFLOP (a quarter of a millisecond of single-core BLAS), so the
overhead, not the maths, sets the speed of training; here it is gone.

Layout. A network is an MLP ``sizes[0] -> sizes[1] -> ... -> sizes[L]`` (ReLU between layers,
none after the last). All its parameters live in one flat float32 vector ``theta`` in torch's
parameter order: W_0 (sizes[1], sizes[0]) row-major as nn.Linear stores it, b_0 (sizes[1]),
W_1, b_1, ...; ``woff[l]`` is where W_l starts and b_l follows it. :class:`CompiledLearner`
makes the torch parameters of the agent *views* of these vectors, and the Adam moments and step
counters of its torch optimisers views of its own buffers. The torch modules, ``state_dict``,
checkpoints and ``set_learning_rates`` therefore see the compiled learner's state with no copy,
and a checkpoint of either backend loads into the other.

Matrix products go through ``np.dot(a, b, out)`` on contiguous 2-D arrays, which numba lowers
to BLAS sgemm; the rest are plain loops. Results agree with torch to float32 rounding (sums are
taken in another order), not bit for bit; each backend on its own is deterministic.
"""

from __future__ import annotations

import ctypes
import glob
import math
import os
from typing import TYPE_CHECKING

import numpy as np
import torch
from numba import njit
from numpy.typing import NDArray

if TYPE_CHECKING:
    from crestrl.agents.ddpg import DDPG

__all__ = [
    "CompiledLearner",
    "actor_forward",
    "critic_input",
    "ddpg_update",
    "rotate",
    "set_blas_threads",
    "to_direction",
]

F32 = NDArray[np.float32]
I64 = NDArray[np.int64]

# Same constant as crestrl.agents.networks._ZERO_NORM: below it u / |u| is (1, 0).
_ZERO_NORM = np.float32(1e-8)
# error_model "numpy": x / 0 gives inf / nan as in torch, and without the Python model's
# zero-divisor check in every division the element loops vectorise (Adam: 47 -> 8 us).
_jit = njit(cache=True, error_model="numpy")


# ----------------------------------------------------------------------------- BLAS threads


def set_blas_threads(n: int) -> bool:
    """Limit the OpenBLAS behind numba's ``np.dot`` (SciPy's copy) to ``n`` threads.

    Numba calls SciPy's BLAS, which, unlike torch, ignores ``torch.set_num_threads``. Left
    alone, OpenBLAS splits products as small as (64, 64) x (64, 128) over every core; on a
    shared 2-core machine that made one such product 2.4 ms instead of 28 us (measured). Returns
    whether a library was found and set (best effort: another BLAS build just keeps its setting).
    """
    import scipy

    root = os.path.dirname(os.path.dirname(scipy.__file__))
    found = False
    patterns = ("scipy.libs/*openblas*", "scipy/.dylibs/*openblas*")
    for path in (p for pat in patterns for p in glob.glob(os.path.join(root, pat))):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_set_num_threads", "openblas_set_num_threads"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(ctypes.c_int(int(n)))
                found = True
                break
    return found


# ----------------------------------------------------------------------------- layout


def mlp_layout(sizes: list[int]) -> tuple[I64, I64, int, int]:
    """(sizes (L+1,), woff (L,), number of parameters, tape width sum(sizes[1:])) of an MLP."""
    woff = np.zeros(len(sizes) - 1, dtype=np.int64)
    off = 0
    for layer in range(len(sizes) - 1):
        woff[layer] = off
        off += sizes[layer + 1] * sizes[layer] + sizes[layer + 1]
    return np.asarray(sizes, dtype=np.int64), woff, off, int(sum(sizes[1:]))


# ----------------------------------------------------------------------------- kernels


@_jit
def _mat(buf: F32, off: int, rows: int, cols: int) -> F32:
    """View of ``rows * cols`` floats of the flat ``buf`` from ``off`` as a C (rows, cols)."""
    return buf[off : off + rows * cols].reshape((rows, cols))


@_jit
def _forward(theta: F32, sizes: I64, woff: I64, x: F32, tape: F32) -> F32:
    """MLP forward pass of the rows x (B, sizes[0]); returns the output (B, sizes[-1]).

    Layer l's output (after its ReLU; the last layer has none) is kept in ``tape`` at
    B * sum(sizes[1:l+1]) for :func:`_backward`; the returned array is the last of them.
    """
    b = x.shape[0]
    n_layers = sizes.shape[0] - 1
    h = x
    off = 0
    for layer in range(n_layers):
        n_in, n_out = sizes[layer], sizes[layer + 1]
        w = _mat(theta, woff[layer], n_out, n_in)
        bias = theta[woff[layer] + n_out * n_in : woff[layer] + n_out * n_in + n_out]
        z = _mat(tape, off, b, n_out)
        np.dot(h, w.T, z)
        hidden = layer < n_layers - 1
        for i in range(b):
            for j in range(n_out):
                v = z[i, j] + bias[j]
                if hidden and v < 0.0:  # ReLU; NaN passes through as in torch
                    v = np.float32(0.0)
                z[i, j] = v
        h = z
        off += b * n_out
    return h


@_jit
def _backward(
    theta: F32,
    sizes: I64,
    woff: I64,
    x: F32,
    tape: F32,
    dtape: F32,
    d_out: F32,
    grad: F32,
    want_grad: bool,
    dx: F32,
    want_dx: bool,
) -> None:
    """Backpropagate d_out (B, sizes[-1]) = dL/d(output) of the last :func:`_forward` (x, tape).

    With ``want_grad`` writes dL/dtheta into ``grad`` (flat, like theta; overwritten, as after
    zero_grad); with ``want_dx`` writes dL/dx into dx (B, sizes[0]). ``dtape`` (as tape) holds
    the gradients of the hidden layers' outputs.
    """
    b = x.shape[0]
    n_layers = sizes.shape[0] - 1
    offs = np.zeros(n_layers, dtype=np.int64)
    for layer in range(1, n_layers):
        offs[layer] = offs[layer - 1] + b * sizes[layer]
    g = d_out
    for layer in range(n_layers - 1, -1, -1):
        n_in, n_out = sizes[layer], sizes[layer + 1]
        w = _mat(theta, woff[layer], n_out, n_in)
        h_in = x if layer == 0 else _mat(tape, offs[layer - 1], b, n_in)
        if want_grad:
            np.dot(g.T, h_in, _mat(grad, woff[layer], n_out, n_in))
            gb = grad[woff[layer] + n_out * n_in : woff[layer] + n_out * n_in + n_out]
            gb[:] = 0.0
            for i in range(b):
                for j in range(n_out):
                    gb[j] += g[i, j]
        if layer > 0:
            g_in = _mat(dtape, offs[layer - 1], b, n_in)
            np.dot(g, w, g_in)
            for i in range(b):
                for j in range(n_in):
                    if not h_in[i, j] > 0.0:  # ReLU backward: torch passes where output > 0
                        g_in[i, j] = 0.0
            g = g_in
        elif want_dx:
            np.dot(g, w, dx)


@_jit
def _clip_grad_norm(grad: F32, max_norm: float) -> None:
    """torch.nn.utils.clip_grad_norm_: scale by min(1, max_norm / (|grad| + 1e-6))."""
    total = 0.0
    for i in range(grad.size):
        total += np.float64(grad[i]) * np.float64(grad[i])
    norm = np.float32(math.sqrt(total))
    coef = np.float32(max_norm) / (norm + np.float32(1e-6))
    if coef > 1.0:
        coef = np.float32(1.0)
    for i in range(grad.size):
        grad[i] *= coef


@_jit
def _adam(
    theta: F32,
    grad: F32,
    m: F32,
    v: F32,
    step: float,
    lr: float,
    beta1: float,
    beta2: float,
    eps: float,
) -> None:
    """One Adam step (no weight decay, no amsgrad) as torch's fused kernel does it.

    ``step`` is the step number after increment (1 at the first step); the bias corrections
    are computed in double, the per-element update in float32.
    """
    step_size = np.float32(lr / (1.0 - beta1**step))
    bc2_sqrt = np.float32(math.sqrt(1.0 - beta2**step))
    c1, c2 = np.float32(1.0 - beta1), np.float32(1.0 - beta2)
    b2, e = np.float32(beta2), np.float32(eps)
    for i in range(theta.size):
        gi = grad[i]
        mi = m[i] + c1 * (gi - m[i])  # exp_avg.lerp_(grad, 1 - beta1)
        vi = b2 * v[i] + c2 * gi * gi
        m[i] = mi
        v[i] = vi
        theta[i] -= step_size * mi / (np.sqrt(vi) / bc2_sqrt + e)


@_jit
def _lerp(target: F32, source: F32, rate: float) -> None:
    """target <- target + rate (source - target) in place, with torch.lerp's two formulas."""
    w = np.float32(rate)
    if w < 0.5:
        for i in range(target.size):
            target[i] = target[i] + w * (source[i] - target[i])
    else:
        w1 = np.float32(1.0) - w
        for i in range(target.size):
            target[i] = source[i] - (source[i] - target[i]) * w1


@_jit
def _critic_action(raw: F32, angle: bool, out: F32, norm: F32) -> None:
    """Actor.to_critic_input: a itself (angle) or u / |u| with (1, 0) below 1e-8 (direction).

    ``raw`` (B, raw_dim) is the actor output after tanh (angle); ``norm`` (B,) gets |u|.
    """
    for i in range(raw.shape[0]):
        if angle:
            out[i, 0] = raw[i, 0]
            norm[i] = abs(raw[i, 0])
            continue
        n = np.float32(math.sqrt(raw[i, 0] * raw[i, 0] + raw[i, 1] * raw[i, 1]))
        norm[i] = n
        if n > _ZERO_NORM:
            out[i, 0] = raw[i, 0] / n
            out[i, 1] = raw[i, 1] / n
        else:
            out[i, 0] = 1.0
            out[i, 1] = 0.0


@_jit
def actor_forward(theta: F32, sizes: I64, woff: I64, obs: F32, angle: bool) -> F32:
    """Raw actor output (B, raw_dim) for obs (B, obs_dim): Actor.forward (tanh for angle)."""
    b = obs.shape[0]
    tape = np.empty(b * np.sum(sizes[1:]), dtype=np.float32)
    raw = _forward(theta, sizes, woff, obs, tape).copy()
    if angle:
        for i in range(b):
            raw[i, 0] = np.tanh(raw[i, 0])
    return raw


@_jit
def ddpg_update(
    actor: F32,
    actor_target: F32,
    critic: F32,
    critic_target: F32,
    a_sizes: I64,
    a_woff: I64,
    c_sizes: I64,
    c_woff: I64,
    a_grad: F32,
    a_m: F32,
    a_v: F32,
    c_grad: F32,
    c_m: F32,
    c_v: F32,
    steps: F32,
    hyper: NDArray[np.float64],
    angle: bool,
    r_obs: F32,
    r_act: F32,
    r_reward: F32,
    r_next: F32,
    r_discount: F32,
    idx: I64,
    ws: tuple[F32, ...],
) -> tuple[float, float, float, float]:
    """One DDPG update (DDPG.update) on the transitions ``idx`` (B,) of the replay arrays.

    Networks, layouts, gradients, Adam moments m / v and ``steps`` (actor, critic; float32 as
    torch keeps them) are updated in place. ``hyper`` = [actor_lr, critic_lr, beta1, beta2, eps,
    target_rate, grad_clip, direction_norm_penalty]; ``ws`` are the work arrays of
    :class:`CompiledLearner`. Returns (critic loss, actor loss, mean Q(s, a), mean y).
    """
    ob, nob, rew, disc, y, xc, dxc, ca, norm, tape_a, dtape_a, tape_c, dtape_c, d_a, d_c = ws
    b = idx.shape[0]
    obs_dim = ob.shape[1]
    act_dim = ca.shape[1]
    actor_lr, critic_lr, beta1, beta2, eps = hyper[0], hyper[1], hyper[2], hyper[3], hyper[4]
    rate, clip, penalty = hyper[5], hyper[6], hyper[7]
    for i in range(b):
        k = idx[i]
        ob[i] = r_obs[k]
        nob[i] = r_next[k]
        rew[i] = r_reward[k]
        disc[i] = r_discount[k]

    # Critic target y = r + discount Q'(s', mu'(s')), no gradient.
    raw = _forward(actor_target, a_sizes, a_woff, nob, tape_a)
    if angle:
        for i in range(b):
            raw[i, 0] = np.tanh(raw[i, 0])
    _critic_action(raw, angle, ca, norm)
    xc[:, :obs_dim] = nob
    xc[:, obs_dim:] = ca
    q_next = _forward(critic_target, c_sizes, c_woff, xc, tape_c)
    for i in range(b):
        y[i] = rew[i] + disc[i] * q_next[i, 0]

    # Critic: minimise mean (Q(s, a) - y)^2 on the replayed actions.
    xc[:, :obs_dim] = ob
    for i in range(b):
        k = idx[i]
        for j in range(act_dim):
            xc[i, obs_dim + j] = r_act[k, j]
    q = _forward(critic, c_sizes, c_woff, xc, tape_c)
    scale = np.float32(2.0 / b)
    critic_loss = 0.0
    q_sum = 0.0
    y_sum = 0.0
    for i in range(b):
        diff = q[i, 0] - y[i]
        critic_loss += np.float64(diff) * np.float64(diff)
        q_sum += q[i, 0]
        y_sum += y[i]
        d_c[i, 0] = scale * diff
    _backward(critic, c_sizes, c_woff, xc, tape_c, dtape_c, d_c, c_grad, True, dxc, False)
    if clip > 0.0:
        _clip_grad_norm(c_grad, clip)
    steps[1] += np.float32(1.0)
    _adam(critic, c_grad, c_m, c_v, steps[1], critic_lr, beta1, beta2, eps)

    # Actor: minimise -mean Q(s, mu(s)) through the updated, frozen critic.
    raw = _forward(actor, a_sizes, a_woff, ob, tape_a)
    if angle:
        for i in range(b):
            raw[i, 0] = np.tanh(raw[i, 0])
    _critic_action(raw, angle, ca, norm)
    xc[:, obs_dim:] = ca
    q_pi = _forward(critic, c_sizes, c_woff, xc, tape_c)
    inv_b = np.float32(1.0 / b)
    actor_loss = 0.0
    for i in range(b):
        actor_loss -= q_pi[i, 0]
        d_c[i, 0] = -inv_b
    actor_loss /= b
    _backward(critic, c_sizes, c_woff, xc, tape_c, dtape_c, d_c, c_grad, False, dxc, True)
    # dL/d(raw output of the actor's last linear layer)
    use_penalty = (not angle) and penalty > 0.0
    pen = np.float32(penalty)
    pen_sum = 0.0
    for i in range(b):
        if angle:
            d_a[i, 0] = dxc[i, obs_dim] * (np.float32(1.0) - raw[i, 0] * raw[i, 0])
            continue
        n = norm[i]
        gx, gy = np.float32(0.0), np.float32(0.0)
        if n > _ZERO_NORM:  # d(u / |u|)/du = (I - u u^T / |u|^2) / |u|
            ux, uy = raw[i, 0], raw[i, 1]
            ax, ay = dxc[i, obs_dim], dxc[i, obs_dim + 1]
            dot = (ax * ux + ay * uy) / (n * n * n)
            gx = ax / n - dot * ux
            gy = ay / n - dot * uy
        if use_penalty:
            pen_sum += np.float64(n - 1.0) * np.float64(n - 1.0)
            if n > 0.0:  # d/du penalty mean (|u| - 1)^2 = penalty 2 (|u| - 1) / B u / |u|
                c = pen * inv_b * np.float32(2.0) * (n - np.float32(1.0)) / n
                gx += c * raw[i, 0]
                gy += c * raw[i, 1]
        d_a[i, 0] = gx
        d_a[i, 1] = gy
    if use_penalty:
        actor_loss += penalty * pen_sum / b
    _backward(actor, a_sizes, a_woff, ob, tape_a, dtape_a, d_a, a_grad, True, dxc, False)
    if clip > 0.0:
        _clip_grad_norm(a_grad, clip)
    steps[0] += np.float32(1.0)
    _adam(actor, a_grad, a_m, a_v, steps[0], actor_lr, beta1, beta2, eps)

    # Soft target updates (eq. 14).
    _lerp(critic_target, critic, rate)
    _lerp(actor_target, actor, rate)
    return critic_loss / b, actor_loss, q_sum / b, y_sum / b


# ----------------------------------------------------------------------------- binding


def _flat_params(module: torch.nn.Module) -> F32:
    """Move the parameters of ``module`` into one new flat float32 vector; they become views."""
    params = list(module.parameters())
    flat = np.empty(sum(p.numel() for p in params), dtype=np.float32)
    off = 0
    with torch.no_grad():
        for p in params:
            n = p.numel()
            flat[off : off + n] = p.detach().numpy().reshape(-1)
            p.data = torch.from_numpy(flat[off : off + n]).view(p.shape)
            off += n
    return flat


class CompiledLearner:
    """The numba backend of one :class:`~crestrl.agents.ddpg.DDPG` (see the module docstring).

    Built by the agent after its torch modules and optimisers; from then on the agent's
    parameters, Adam moments and Adam steps are views of the arrays held here. Call
    :meth:`bind_optimizers` again whenever the optimisers' state was replaced (load_state_dict).
    """

    def __init__(self, agent: DDPG) -> None:
        cfg = agent.config
        if cfg.torch_threads > 0:
            set_blas_threads(cfg.torch_threads)
        self.agent = agent
        self.angle = cfg.action == "angle"
        hidden = list(cfg.hidden)
        raw_dim, act_dim = agent.raw_dim, agent.critic_dim
        self.a_sizes, self.a_woff, a_n, self.a_width = mlp_layout([agent.obs_dim, *hidden, raw_dim])
        self.c_sizes, self.c_woff, c_n, self.c_width = mlp_layout(
            [agent.obs_dim + act_dim, *hidden, 1]
        )
        self.actor = _flat_params(agent.actor)
        self.actor_target = _flat_params(agent.actor_target)
        self.critic = _flat_params(agent.critic)
        self.critic_target = _flat_params(agent.critic_target)
        if (self.actor.size, self.critic.size) != (a_n, c_n):
            raise RuntimeError("compiled layout does not match the torch networks")
        self.a_grad = np.zeros(a_n, dtype=np.float32)
        self.c_grad = np.zeros(c_n, dtype=np.float32)
        self.a_m = np.zeros(a_n, dtype=np.float32)
        self.a_v = np.zeros(a_n, dtype=np.float32)
        self.c_m = np.zeros(c_n, dtype=np.float32)
        self.c_v = np.zeros(c_n, dtype=np.float32)
        self.steps = np.zeros(2, dtype=np.float32)  # Adam steps of actor, critic
        self.hyper = np.zeros(8, dtype=np.float64)
        self._ws: tuple[F32, ...] = ()
        self.bind_optimizers()

    def bind_optimizers(self) -> None:
        """Take over the Adam state of the agent's torch optimisers (after any load).

        Copies each parameter's exp_avg, exp_avg_sq and step (zeros for a fresh optimiser)
        into this learner's buffers, then replaces them in the optimiser state by views of
        those buffers, so the optimisers' state_dict always shows the current state.
        """
        agent = self.agent
        jobs = (
            (agent.actor_opt, agent.actor, self.a_m, self.a_v, 0),
            (agent.critic_opt, agent.critic, self.c_m, self.c_v, 1),
        )
        for opt, module, m, v, k in jobs:
            (group,) = opt.param_groups
            if group["weight_decay"] or group["amsgrad"] or group["maximize"]:
                raise ValueError("the numba backend implements plain Adam only")
            steps = set()
            off = 0
            for p in module.parameters():
                n = p.numel()
                st = opt.state[p]
                if st:
                    m[off : off + n] = st["exp_avg"].detach().reshape(-1).numpy()
                    v[off : off + n] = st["exp_avg_sq"].detach().reshape(-1).numpy()
                    steps.add(float(st["step"]))
                else:
                    m[off : off + n] = 0.0
                    v[off : off + n] = 0.0
                    steps.add(0.0)
                st["exp_avg"] = torch.from_numpy(m[off : off + n]).view(p.shape)
                st["exp_avg_sq"] = torch.from_numpy(v[off : off + n]).view(p.shape)
                st["step"] = torch.from_numpy(self.steps[k : k + 1]).view(())
                off += n
            if len(steps) != 1:
                raise ValueError(f"Adam steps differ between parameters: {sorted(steps)}")
            self.steps[k] = steps.pop()
        a_group, c_group = agent.actor_opt.param_groups[0], agent.critic_opt.param_groups[0]
        adam = (*a_group["betas"], a_group["eps"])
        if adam != (*c_group["betas"], c_group["eps"]):
            raise ValueError("the numba backend needs equal Adam betas and eps for both networks")
        self.hyper[2:5] = adam

    def _workspace(self, b: int) -> tuple[F32, ...]:
        """Work arrays of ddpg_update for batch b, allocated once per batch size."""
        if self._ws and self._ws[0].shape[0] == b:
            return self._ws
        d = self.agent.obs_dim
        a, r = self.agent.critic_dim, self.agent.raw_dim

        def z(*shape: int) -> F32:
            return np.zeros(shape, dtype=np.float32)

        self._ws = (
            z(b, d),  # obs
            z(b, d),  # next obs
            z(b),  # reward
            z(b),  # discount
            z(b),  # y
            z(b, d + a),  # critic input [s, a]
            z(b, d + a),  # its gradient
            z(b, a),  # critic input action of the actor
            z(b),  # |u|
            z(b * self.a_width),  # actor tape
            z(b * self.a_width),  # actor gradient tape
            z(b * self.c_width),  # critic tape
            z(b * self.c_width),  # critic gradient tape
            z(b, r),  # dL / d actor output
            z(b, 1),  # dL / d Q
        )
        return self._ws

    def update(
        self, obs: F32, act: F32, reward: F32, next_obs: F32, discount: F32, idx: I64
    ) -> tuple[float, float, float, float]:
        """One update on rows ``idx`` of the arrays (replay ring or a minibatch): ddpg_update."""
        agent = self.agent
        cfg = agent.config
        hyper = self.hyper
        hyper[0] = agent.actor_opt.param_groups[0]["lr"]
        hyper[1] = agent.critic_opt.param_groups[0]["lr"]
        hyper[5] = cfg.target_rate
        hyper[6] = cfg.grad_clip
        hyper[7] = cfg.direction_norm_penalty
        return ddpg_update(
            self.actor,
            self.actor_target,
            self.critic,
            self.critic_target,
            self.a_sizes,
            self.a_woff,
            self.c_sizes,
            self.c_woff,
            self.a_grad,
            self.a_m,
            self.a_v,
            self.c_grad,
            self.c_m,
            self.c_v,
            self.steps,
            hyper,
            self.angle,
            obs,
            act,
            reward,
            next_obs,
            discount,
            idx,
            self._workspace(idx.shape[0]),
        )

    def raw_actions(self, obs: F32, target: bool = False) -> F32:
        """Actor.forward of the online (or target) actor for obs (B, obs_dim), float32."""
        theta = self.actor_target if target else self.actor
        return actor_forward(
            theta, self.a_sizes, self.a_woff, np.ascontiguousarray(obs), self.angle
        )


# Acting helpers: compiled because at one or a few dozen rows NumPy's per-call overhead of a
# dozen small array ops (~10 us each function) is most of their cost.


@_jit
def _unit(raw: F32) -> F32:
    """u / |u| per row of raw (B, 2) in float32, (1, 0) where |u| <= 1e-8 (Actor.to_direction)."""
    out = np.empty_like(raw)
    for i in range(raw.shape[0]):
        x, y = raw[i, 0], raw[i, 1]
        n = np.sqrt(x * x + y * y)
        if n > _ZERO_NORM:
            out[i, 0] = x / n
            out[i, 1] = y / n
        else:
            out[i, 0] = 1.0
            out[i, 1] = 0.0
    return out


@_jit
def rotate(u: F32, angle: NDArray[np.float64]) -> F32:
    """Rows of u (B, 2) turned counter-clockwise by angle (B,) radians, computed in float64."""
    out = np.empty_like(u)
    for i in range(u.shape[0]):
        c, s = np.cos(angle[i]), np.sin(angle[i])
        x, y = np.float64(u[i, 0]), np.float64(u[i, 1])
        out[i, 0] = c * x - s * y
        out[i, 1] = s * x + c * y
    return out


def to_direction(raw: F32, angle: bool) -> NDArray[np.float64]:
    """Twin of Actor.to_direction: unit directions (B, 2) float64 from raw (B, raw_dim)."""
    if angle:
        psi = np.float32(math.pi) * (raw[:, 0] + np.float32(1.0))
        return np.stack((np.cos(psi), np.sin(psi)), axis=-1).astype(np.float64)
    return _unit(np.ascontiguousarray(raw)).astype(np.float64)


def critic_input(raw: F32, angle: bool) -> F32:
    """Twin of Actor.to_critic_input: raw (angle) or u / |u| (direction), float32."""
    return raw.astype(np.float32, copy=True) if angle else _unit(np.ascontiguousarray(raw))
