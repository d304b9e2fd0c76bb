"""Compiled DDPG learner: the backend ``DDPGConfig.backend = "numba"``.

:class:`NumbaBackend` implements :class:`crestrl.agents.backends.protocol.Backend` with the
arithmetic of the torch reference (``TorchBackend`` in
:mod:`crestrl.agents.backends.torch_backend`): one whole update (critic step, actor step, both
Adam steps, soft target updates) in one numba call, :func:`ddpg_update`, and the actor's forward
pass for acting, on float32 buffers. A torch update at these sizes is mostly per-op overhead,
not arithmetic; here that overhead is gone (docs/model/agents.md 2.9, "Learner backends", has the
measurements).

Layout. A network is an MLP ``sizes[0] -> sizes[1] -> ... -> sizes[L]`` (ReLU between layers,
none after the last). All its parameters live in one flat float32 vector ``theta`` in torch's
parameter order: W_0 (sizes[1], sizes[0]) row-major as nn.Linear stores it, b_0 (sizes[1]),
W_1, b_1, ...; ``woff[l]`` is where W_l starts and b_l follows it (:class:`Net`). The backend
makes the torch parameters of its :class:`~crestrl.agents.backends.protocol.LearnerState`
*views* of these vectors, and the Adam moments and step counters of its optimisers views of its
own buffers. The torch modules, ``state_dict``, checkpoints and learning-rate changes therefore
see the compiled state with no copy, and a checkpoint of either backend loads into the other.

Matrix products go through ``np.dot(a, b, out)`` on contiguous 2-D arrays, which numba lowers
to BLAS sgemm; the rest are plain loops. Results agree with torch to float32 rounding (sums are
taken in another order), not bit for bit; each backend on its own is deterministic.
"""

from __future__ import annotations

import ctypes
import glob
import math
import os
from typing import Any, NamedTuple

import numpy as np
import torch
from numba import njit
from numpy.typing import NDArray

from crestrl.actions import UNIT_EPS, angle_to_psi
from crestrl.agents.backends.protocol import LOG_KEYS, Batch, LearnerState, Logs
from crestrl.config import DDPGConfig

__all__ = [
    "Hyper",
    "Net",
    "NumbaBackend",
    "Work",
    "actor_forward",
    "critic_input",
    "ddpg_update",
    "rotate",
    "set_blas_threads",
    "to_direction",
]

F32 = NDArray[np.float32]
I64 = NDArray[np.int64]

# Outputs no longer than this have no direction, as in the env (crestrl.actions).
_ZERO_NORM = np.float32(UNIT_EPS)
# error_model "numpy": x / 0 gives inf / nan as in torch, and the element loops vectorise.
_jit = njit(cache=True, error_model="numpy")


# ----------------------------------------------------------------------------- BLAS threads


def set_blas_threads(n: int) -> bool:
    """Limit the OpenBLAS behind numba's ``np.dot`` (SciPy's copy) to ``n`` threads.

    Numba calls SciPy's BLAS, which, unlike torch, ignores ``torch.set_num_threads``, and left
    alone splits even the learner's small products over every core, which is far slower on a
    busy machine. Returns whether a library was found and set (best effort: another BLAS build
    just keeps its setting).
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
    """Actor.to_critic_input: a itself (angle) or u / |u|, (0, 0) up to UNIT_EPS (direction).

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
            out[i, 0] = 0.0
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


# ----------------------------------------------------------------------------- update


class Net(NamedTuple):
    """One network of the update and its training state, all float32 but the layout."""

    theta: F32  # parameters, flat in torch's order (see the module docstring)
    target: F32  # the target network's parameters, same layout
    sizes: I64  # layer widths (L+1,)
    woff: I64  # where each layer's weight starts in theta (L,)
    grad: F32  # dL/dtheta, like theta
    m: F32  # Adam first moment, like theta
    v: F32  # Adam second moment, like theta
    step: F32  # (1,) Adam steps done (float32, as torch keeps it)


class Hyper(NamedTuple):
    """Settings of one update: Adam's (from the optimisers) and DDPGConfig's."""

    actor_lr: float
    critic_lr: float
    beta1: float
    beta2: float
    eps: float
    target_rate: float  # phi of eq. 14
    grad_clip: float  # max gradient norm, 0 for none
    direction_norm_penalty: float  # weight of mean (|u| - 1)^2 for action "direction"
    angle: bool  # action "angle" (tanh output a) rather than "direction" (u)


class Work(NamedTuple):
    """Work arrays of :func:`ddpg_update` for batch B (float32, allocated once per B)."""

    obs: F32  # (B, obs_dim) gathered s (the critic's: with time_input the time left last)
    next_obs: F32  # (B, obs_dim) gathered s'
    actor_obs: F32  # (B, actor obs_dim) s as the actor sees it (``obs`` itself without time)
    actor_next_obs: F32  # (B, actor obs_dim) s' as the actor sees it
    reward: F32  # (B,)
    discount: F32  # (B,)
    y: F32  # (B,) critic targets
    x_critic: F32  # (B, obs_dim + act_dim) critic input [s, a]
    dx_critic: F32  # (B, obs_dim + act_dim) its gradient
    action: F32  # (B, act_dim) critic-input action of an actor
    norm: F32  # (B,) |u| of the actor's raw output
    tape_actor: F32  # (B * actor width,) layer outputs
    dtape_actor: F32  # (B * actor width,) their gradients
    tape_critic: F32  # (B * critic width,)
    dtape_critic: F32  # (B * critic width,)
    d_actor: F32  # (B, raw_dim) dL / d actor output
    d_q: F32  # (B, 1) dL / d Q


@_jit
def _actor_raw(actor: F32, sizes: I64, woff: I64, obs: F32, tape: F32, angle: bool) -> F32:
    """Actor.forward into ``tape``: the last layer's output, through tanh for "angle"."""
    raw = _forward(actor, sizes, woff, obs, tape)
    if angle:
        for i in range(obs.shape[0]):
            raw[i, 0] = np.tanh(raw[i, 0])
    return raw


@_jit
def _critic_backward(critic: Net, w: Work, want_grad: bool, want_dx: bool) -> None:
    """:func:`_backward` of the critic's last forward pass (``w.x_critic``) for ``w.d_q``."""
    _backward(
        critic.theta,
        critic.sizes,
        critic.woff,
        w.x_critic,
        w.tape_critic,
        w.dtape_critic,
        w.d_q,
        critic.grad,
        want_grad,
        w.dx_critic,
        want_dx,
    )


@_jit
def ddpg_update(
    actor: Net, critic: Net, hyper: Hyper, batch: Batch, w: Work
) -> tuple[float, float, float, float]:
    """One DDPG update (TorchBackend.update) on the rows ``batch.rows`` (B,) of its arrays.

    The parameters, targets, gradients, Adam moments and steps of ``actor`` and ``critic`` are
    updated in place; ``w`` holds the work arrays. Returns (critic loss, actor loss,
    mean Q(s, a), mean y).
    """
    h = hyper
    b = batch.rows.shape[0]
    obs_dim = w.obs.shape[1]
    act_dim = w.action.shape[1]
    d_actor = w.actor_obs.shape[1]
    for i in range(b):
        k = batch.rows[i]
        w.obs[i] = batch.obs[k]
        w.next_obs[i] = batch.next_obs[k]
        w.reward[i] = batch.reward[k]
        w.discount[i] = batch.discount[k]
    if d_actor != obs_dim:  # time_input: the actor's columns without the time left
        w.actor_obs[:, :] = w.obs[:, :d_actor]
        w.actor_next_obs[:, :] = w.next_obs[:, :d_actor]

    # Critic target y = r + discount Q'(s', mu'(s')), no gradient.
    raw = _actor_raw(actor.target, actor.sizes, actor.woff, w.actor_next_obs, w.tape_actor, h.angle)
    _critic_action(raw, h.angle, w.action, w.norm)
    w.x_critic[:, :obs_dim] = w.next_obs
    w.x_critic[:, obs_dim:] = w.action
    q_next = _forward(critic.target, critic.sizes, critic.woff, w.x_critic, w.tape_critic)
    for i in range(b):
        w.y[i] = w.reward[i] + w.discount[i] * q_next[i, 0]

    # Critic: minimise mean (Q(s, a) - y)^2 on the replayed actions.
    w.x_critic[:, :obs_dim] = w.obs
    for i in range(b):
        k = batch.rows[i]
        for j in range(act_dim):
            w.x_critic[i, obs_dim + j] = batch.act[k, j]
    q = _forward(critic.theta, critic.sizes, critic.woff, w.x_critic, w.tape_critic)
    scale = np.float32(2.0 / b)
    critic_loss = 0.0
    q_sum = 0.0
    y_sum = 0.0
    for i in range(b):
        diff = q[i, 0] - w.y[i]
        critic_loss += np.float64(diff) * np.float64(diff)
        q_sum += q[i, 0]
        y_sum += w.y[i]
        w.d_q[i, 0] = scale * diff
    _critic_backward(critic, w, want_grad=True, want_dx=False)
    _adam_step(critic, h.critic_lr, h)

    # Actor: minimise -mean Q(s, mu(s)) through the updated, frozen critic.
    raw = _actor_raw(actor.theta, actor.sizes, actor.woff, w.actor_obs, w.tape_actor, h.angle)
    _critic_action(raw, h.angle, w.action, w.norm)
    w.x_critic[:, obs_dim:] = w.action
    q_pi = _forward(critic.theta, critic.sizes, critic.woff, w.x_critic, w.tape_critic)
    inv_b = np.float32(1.0 / b)
    actor_loss = 0.0
    for i in range(b):
        actor_loss -= q_pi[i, 0]
        w.d_q[i, 0] = -inv_b
    actor_loss /= b
    _critic_backward(critic, w, want_grad=False, want_dx=True)
    # dL/d(raw output of the actor's last linear layer)
    use_penalty = (not h.angle) and h.direction_norm_penalty > 0.0
    pen = np.float32(h.direction_norm_penalty)
    pen_sum = 0.0
    dxc, d_a = w.dx_critic, w.d_actor
    for i in range(b):
        if h.angle:
            d_a[i, 0] = dxc[i, obs_dim] * (np.float32(1.0) - raw[i, 0] * raw[i, 0])
            continue
        n = w.norm[i]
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
        actor_loss += h.direction_norm_penalty * pen_sum / b
    _backward(
        actor.theta,
        actor.sizes,
        actor.woff,
        w.actor_obs,
        w.tape_actor,
        w.dtape_actor,
        d_a,
        actor.grad,
        True,
        w.dx_critic,
        False,
    )
    _adam_step(actor, h.actor_lr, h)

    # Soft target updates (eq. 14).
    _lerp(critic.target, critic.theta, h.target_rate)
    _lerp(actor.target, actor.theta, h.target_rate)
    return critic_loss / b, actor_loss, q_sum / b, y_sum / b


@_jit
def _adam_step(net: Net, lr: float, h: Hyper) -> None:
    """Clip net's gradient (grad_clip > 0), count the step, apply Adam with rate ``lr``."""
    if h.grad_clip > 0.0:
        _clip_grad_norm(net.grad, h.grad_clip)
    net.step[0] += np.float32(1.0)
    _adam(net.theta, net.grad, net.m, net.v, net.step[0], lr, h.beta1, h.beta2, h.eps)


# ----------------------------------------------------------------------------- the backend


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


def _bind_adam(opt: torch.optim.Adam, module: torch.nn.Module, net: Net) -> None:
    """Take over the Adam state of ``opt`` for ``module`` into ``net``'s m, v and step.

    Copies each parameter's exp_avg, exp_avg_sq and step (zeros for a fresh optimiser) into
    the flat buffers, then replaces them in the optimiser state by views of those buffers, so
    the optimiser's state_dict always shows the current state.
    """
    (group,) = opt.param_groups
    if group["weight_decay"] or group["amsgrad"] or group["maximize"]:
        raise ValueError("the numba backend implements plain Adam only")
    steps = set()
    off = 0
    for p in module.parameters():
        n = p.numel()
        st = opt.state[p]
        if st:
            net.m[off : off + n] = st["exp_avg"].detach().reshape(-1).numpy()
            net.v[off : off + n] = st["exp_avg_sq"].detach().reshape(-1).numpy()
            steps.add(float(st["step"]))
        else:
            net.m[off : off + n] = 0.0
            net.v[off : off + n] = 0.0
            steps.add(0.0)
        st["exp_avg"] = torch.from_numpy(net.m[off : off + n]).view(p.shape)
        st["exp_avg_sq"] = torch.from_numpy(net.v[off : off + n]).view(p.shape)
        st["step"] = torch.from_numpy(net.step).view(())
        off += n
    if len(steps) != 1:
        raise ValueError(f"Adam steps differ between parameters: {sorted(steps)}")
    net.step[0] = steps.pop()


def _net(module: torch.nn.Module, target: torch.nn.Module, sizes: list[int]) -> Net:
    """The compiled layout of ``module`` and its target; their torch parameters become views."""
    sizes_arr, woff, n, _ = mlp_layout(sizes)
    theta, theta_target = _flat_params(module), _flat_params(target)
    if theta.size != n:
        raise RuntimeError("compiled layout does not match the torch networks")

    def zeros(k: int) -> F32:
        return np.zeros(k, dtype=np.float32)

    return Net(theta, theta_target, sizes_arr, woff, zeros(n), zeros(n), zeros(n), zeros(1))


class NumbaBackend:
    """The compiled backend on a :class:`~crestrl.agents.backends.protocol.LearnerState`.

    At construction the torch parameters of the state become views of this backend's flat
    vectors, and the Adam moments and steps of its optimisers views of its buffers (again after
    every :meth:`load_state_dict`): the modules, their state_dict and checkpoints see the
    compiled state with no copy, and the optimisers' learning rates reach the kernel.
    """

    def __init__(self, state: LearnerState, config: DDPGConfig) -> None:
        if config.torch_threads > 0:
            set_blas_threads(config.torch_threads)
        self.state = state
        self.config = config
        self.angle = config.action == "angle"
        hidden = list(config.hidden)
        obs_dim, raw_dim, act_dim = state.actor.obs_dim, state.actor.raw_dim, state.critic.act_dim
        critic_in = state.critic.obs_dim + act_dim  # with time_input one column more
        self.actor = _net(state.actor, state.actor_target, [obs_dim, *hidden, raw_dim])
        self.critic = _net(state.critic, state.critic_target, [critic_in, *hidden, 1])
        self._bind_optimizers()
        self._work: Work | None = None

    def _bind_optimizers(self) -> None:
        s = self.state
        _bind_adam(s.actor_opt, s.actor, self.actor)
        _bind_adam(s.critic_opt, s.critic, self.critic)
        a_group, c_group = s.actor_opt.param_groups[0], s.critic_opt.param_groups[0]
        if (*a_group["betas"], a_group["eps"]) != (*c_group["betas"], c_group["eps"]):
            raise ValueError("the numba backend needs equal Adam betas and eps for both networks")

    def _workspace(self, b: int) -> Work:
        """Work arrays of ddpg_update for batch b, allocated once per batch size."""
        if self._work is not None and self._work.obs.shape[0] == b:
            return self._work
        d, dc = self.state.actor.obs_dim, self.state.critic.obs_dim
        a, r = self.state.critic.act_dim, self.state.actor.raw_dim
        wa = b * int(self.actor.sizes[1:].sum())
        wc = b * int(self.critic.sizes[1:].sum())

        def z(*shape: int) -> F32:
            return np.zeros(shape, dtype=np.float32)

        obs, next_obs = z(b, dc), z(b, dc)
        self._work = Work(
            obs=obs,
            next_obs=next_obs,
            # the same arrays when the critic sees what the actor sees
            actor_obs=obs if dc == d else z(b, d),
            actor_next_obs=next_obs if dc == d else z(b, d),
            reward=z(b),
            discount=z(b),
            y=z(b),
            x_critic=z(b, dc + a),
            dx_critic=z(b, dc + a),
            action=z(b, a),
            norm=z(b),
            tape_actor=z(wa),
            dtape_actor=z(wa),
            tape_critic=z(wc),
            dtape_critic=z(wc),
            d_actor=z(b, r),
            d_q=z(b, 1),
        )
        return self._work

    def _hyper(self) -> Hyper:
        a_group = self.state.actor_opt.param_groups[0]
        c_group = self.state.critic_opt.param_groups[0]
        beta1, beta2 = a_group["betas"]
        cfg = self.config
        return Hyper(
            actor_lr=float(a_group["lr"]),
            critic_lr=float(c_group["lr"]),
            beta1=float(beta1),
            beta2=float(beta2),
            eps=float(a_group["eps"]),
            target_rate=float(cfg.target_rate),
            grad_clip=float(cfg.grad_clip),
            direction_norm_penalty=float(cfg.direction_norm_penalty),
            angle=self.angle,
        )

    def update(self, batch: Batch) -> Logs:
        """One update on the rows of ``batch``: :func:`ddpg_update`."""
        work = self._workspace(batch.rows.shape[0])
        out = ddpg_update(self.actor, self.critic, self._hyper(), batch, work)
        return {k: float(v) for k, v in zip(LOG_KEYS, out, strict=True)}

    def raw_actions(self, obs: F32, target: bool) -> F32:
        """Actor.forward of the online (or target) actor for obs (B, obs_dim), float32."""
        theta = self.actor.target if target else self.actor.theta
        net = self.actor
        return actor_forward(theta, net.sizes, net.woff, np.ascontiguousarray(obs), self.angle)

    def directions(self, raw: F32) -> NDArray[np.float64]:
        """Unit force directions (B, 2) of raw actions (as ``Actor.to_direction``)."""
        return to_direction(raw, self.angle)

    def critic_input(self, raw: F32) -> F32:
        """Critic-input actions of raw actions (as ``Actor.to_critic_input``)."""
        return critic_input(raw, self.angle)

    def rotate(self, u: F32, angle: NDArray[np.float64]) -> F32:
        """Rows of u (B, 2) turned counter-clockwise by angle (B,) radians."""
        return rotate(u, angle)

    def state_dict(self) -> dict[str, Any]:
        """The checkpoint entries, as the torch reference's (views of this backend's buffers)."""
        return self.state.state_dict()  # the torch tensors are views of this backend's buffers

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a checkpoint of either backend into this one's buffers."""
        self.state.load_state_dict(state)  # copies into the parameter views ...
        self._bind_optimizers()  # ... but replaces the optimisers' state tensors


# Acting helpers: compiled because at a few dozen rows NumPy's per-call overhead dominates.


@_jit
def _unit(raw: F32) -> F32:
    """u / |u| per row of raw (B, 2) in float32, (0, 0) where |u| <= UNIT_EPS: the numba twin of
    :func:`crestrl.actions.action_to_direction` ("direction") and Actor.to_direction."""
    out = np.empty_like(raw)
    for i in range(raw.shape[0]):
        x, y = raw[i, 0], raw[i, 1]
        n = np.sqrt(x * x + y * y)
        if n > _ZERO_NORM:
            out[i, 0] = x / n
            out[i, 1] = y / n
        else:
            out[i, 0] = 0.0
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
        psi = angle_to_psi(raw[:, 0])  # float32, as torch computes it
        return np.stack((np.cos(psi), np.sin(psi)), axis=-1).astype(np.float64)
    return _unit(np.ascontiguousarray(raw)).astype(np.float64)


def critic_input(raw: F32, angle: bool) -> F32:
    """Twin of Actor.to_critic_input: raw (angle) or u / |u| (direction), float32."""
    return raw.astype(np.float32, copy=True) if angle else _unit(np.ascontiguousarray(raw))
