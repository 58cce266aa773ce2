"""Message delivery on the arcs of A: packet loss, delay, silent senders, hold-last-value.

Agents exchange their formation reference ``xi_j = p_j - Delta_j`` (eq. 2 sums
``xi_j - xi_i``). On each arc of A that is in range (eq. 11) a message is delivered unless

* the sender has stopped transmitting (an agent failure), or
* the packet is lost: Bernoulli per arc and step, or bursty by the Gilbert-Elliott
  two-state chain (good/bad, each with its own loss probability).

A delivered message carries ``xi_j(k - d)`` for a delay of ``d`` steps. When a message is
not delivered, ``on_loss = "drop"`` removes the term for that step; ``"hold"`` uses the
last value received on that arc (if any). A range break (eq. 11) always removes the term.
Loss draws use the run's generator only when a loss model is set, so a fault-free run
draws nothing and is bit-identical to a run without this module.

Shapes: ``history`` ``(d + 1, B, N, 2)``; ``bad``, ``have_held`` ``(B, E)``; ``held`` ``(B, E, 2)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CommState", "Delivery", "init_comm", "deliver"]


@dataclass(frozen=True)
class CommState:
    k: int
    history: np.ndarray
    bad: np.ndarray
    held: np.ndarray
    have_held: np.ndarray


@dataclass(frozen=True)
class Delivery:
    value: np.ndarray      # (B, E, 2) reference used on each arc
    active: np.ndarray     # (B, E) the arc's term is in eq. (2) this step
    lost: np.ndarray       # (B, E) in range, sender transmitting, packet lost
    silent: np.ndarray     # (B, E) in range, sender not transmitting


def init_comm(xi: np.ndarray, n_arcs: int, *, delay_steps: int) -> CommState:
    b = xi.shape[0]
    return CommState(
        k=0,
        history=np.repeat(xi[None], delay_steps + 1, axis=0),
        bad=np.zeros((b, n_arcs), bool),
        held=np.zeros((b, n_arcs, 2)),
        have_held=np.zeros((b, n_arcs), bool),
    )


def _losses(state: CommState, faults, rng, shape) -> tuple[np.ndarray, np.ndarray]:
    if faults.loss_model == "none":
        return np.zeros(shape, bool), state.bad
    if faults.loss_model == "bernoulli":
        return rng.random(shape) < faults.loss_probability, state.bad
    u = rng.random(shape)
    bad = np.where(state.bad, u >= faults.bad_to_good, u < faults.good_to_bad)
    p = np.where(bad, faults.loss_bad, faults.loss_good)
    return rng.random(shape) < p, bad


def deliver(state: CommState, xi: np.ndarray, range_up: np.ndarray, transmitting: np.ndarray,
            arcs: np.ndarray, faults, rng: np.random.Generator) -> tuple[CommState, Delivery]:
    """One step of message delivery; ``xi`` ``(B, N, 2)``, ``range_up`` ``(B, E)``,
    ``transmitting`` ``(B, N)`` bool."""
    span = state.history.shape[0]
    if span == 1:
        history, delayed = state.history, xi
    else:
        history = state.history.copy()
        history[state.k % span] = xi
        delayed = history[(state.k + 1) % span]            # xi(k - d), or xi(0) early on
    j = arcs[:, 1]
    msg = delayed[:, j]
    lost, bad = _losses(state, faults, rng, range_up.shape)
    sending = transmitting[:, j]
    delivered = range_up & sending & ~lost
    if faults.on_loss == "hold":
        held = np.where(delivered[..., None], msg, state.held)
        have_held = state.have_held | delivered
        active = range_up & have_held
        value = held
    else:
        held, have_held = state.held, state.have_held
        active = delivered
        value = msg
    nxt = CommState(k=state.k + 1, history=history, bad=bad, held=held, have_held=have_held)
    return nxt, Delivery(value=value, active=active, lost=range_up & sending & lost, silent=range_up & ~sending)
