"""Start the generalist from a teacher: greedy on each training part's own rendered matrix, imitated by DAgger.

PPO from scratch learns slowly what greedy knows at once (take the view that adds most). On the
training parts the dataset holds every action's rendered measurement, so greedy's choice is known in
any state. Round 0 records greedy's own episodes; each later round rolls out the current policy
and labels the states it visits with greedy's choice there (DAgger: the policy learns to recover
from its own mistakes, not only to follow greedy's path). The policy (its actor and critic, the same
MaskablePPO network PPO then fine-tunes) maximises the likelihood of the teacher's actions under the
action mask and regresses its value on the teacher's discounted return. The teacher never reaches
the policy's observation: it sees only the CAD and the views taken (vpdrake.rl.generalist.observation).

Hand-written (about fifty lines) because the `imitation` library's BC/DAgger take no action masks.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import scipy.sparse as sp


def greedy_action(visibility, weights: np.ndarray, covered: np.ndarray, available: np.ndarray) -> int:
    """The available action (row of visibility (A, n), dense or sparse) adding the most uncovered area; ties to
    the lowest index."""
    gain = np.asarray(visibility @ np.where(covered, 0.0, weights)).ravel()
    gain[~available] = -1.0
    return int(np.argmax(gain))


def _rows(part) -> sp.csr_matrix:
    """The part's rendered visibility (A, n) as a sparse matrix: a gain is one sparse product."""
    return sp.csr_matrix(part.visibility, dtype=np.float64)


def _episodes(env, rows: Sequence[sp.csr_matrix], budgets: Sequence[int], policy, gamma: float):
    """(observations, masks, teacher actions, teacher returns) of the states visited by `policy` (None: greedy)
    on every part of `env`; rows[i]: part i's visibility as `_rows` gives it."""
    obs_v, obs_x, masks, acts, rets = [], [], [], [], []
    for i, p in enumerate(env.parts):
        for budget in budgets:
            obs, _ = env.reset(options={"part": i, "budget": budget})
            s = env.state
            while not s.done:
                teacher, ret = _greedy_rollout(p, rows[i], s, gamma)
                obs_v.append(obs["voxels"]), obs_x.append(obs["vector"]), masks.append(s.action_mask().copy())
                acts.append(teacher)
                rets.append(ret)
                a = teacher if policy is None else int(policy.predict(obs, action_masks=s.action_mask(),
                                                                      deterministic=True)[0])
                obs, _, _, _, _ = env.step(a)
    return (np.array(obs_v), np.array(obs_x), np.array(masks), np.array(acts), np.array(rets, dtype=np.float32))


def _greedy_rollout(part, rows: sp.csr_matrix, state, gamma: float) -> tuple[int, float]:
    """Greedy from `state` (not changed) to the end of its budget: its first action (the teacher's label) and the
    discounted sum of the coverage it adds (the value's target). The state must have an action left."""
    covered, available = state.covered.copy(), state.action_mask().copy()
    first, total, discount = -1, 0.0, 1.0
    for _ in range(state.budget - state.step):
        if not available.any():
            break
        a = greedy_action(rows, part.weights, covered, available)
        first = a if first < 0 else first
        new = part.visibility[a] & ~covered
        total += discount * float(part.weights[new].sum() / part.weights.sum())
        covered |= new
        available[a] = False
        discount *= gamma
    return first, total


def imitate_greedy(model, env, budgets: Sequence[int], rounds: int = 3, epochs: int = 8, batch_size: int = 128,
                   lr: float = 1e-3, progress: Callable[[int, int], None] | None = None) -> dict:
    """DAgger from greedy into `model` (a MaskablePPO on `env`, a GeneralistEnv): `rounds` rounds over every part
    and budget, `epochs` passes over the data gathered so far per round at learning rate `lr` (PPO's own is
    restored after). Returns the per-round statistics."""
    import torch
    from torch.nn import functional as F

    policy = model.policy
    ppo_lr = [g["lr"] for g in policy.optimizer.param_groups]
    for g in policy.optimizer.param_groups:
        g["lr"] = lr
    rng = np.random.default_rng(model.seed)
    rows = [_rows(p) for p in env.parts]  # once: every round's teacher reads them
    data: list = []
    history = []
    for r in range(rounds):
        gathered = _episodes(env, rows, budgets, None if r == 0 else model, model.gamma)
        data.append(gathered)
        v, x, m, a, g = (np.concatenate([d[k] for d in data]) for k in range(5))
        chosen = np.concatenate([model.predict({"voxels": v[c], "vector": x[c]}, action_masks=m[c], deterministic=True)[0]
                                 for c in np.array_split(np.arange(len(a)), max(1, len(a) // 256))])
        agree = float(np.mean(chosen == a))
        policy.set_training_mode(True)
        losses = []
        for _ in range(epochs):
            for batch in np.array_split(rng.permutation(len(a)), max(1, len(a) // batch_size)):
                obs = {"voxels": torch.as_tensor(v[batch]), "vector": torch.as_tensor(x[batch])}
                values, log_prob, _ = policy.evaluate_actions(obs, torch.as_tensor(a[batch]),
                                                              action_masks=torch.as_tensor(m[batch]))
                loss = -log_prob.mean() + 0.5 * F.mse_loss(values.flatten(), torch.as_tensor(g[batch]))
                policy.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(policy.parameters(), model.max_grad_norm)
                policy.optimizer.step()
                losses.append(float(loss.detach()))
        policy.set_training_mode(False)
        history.append({"round": r, "states": int(len(a)), "agreement_before": agree, "loss": float(np.mean(losses))})
        if progress:
            progress(r + 1, rounds)
    for g, value in zip(policy.optimizer.param_groups, ppo_lr):
        g["lr"] = value
    return {"rounds": history}
