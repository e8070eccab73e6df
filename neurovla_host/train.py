"""Behaviour cloning of the whole policy on recorded episodes (``spinal-hw train``).

The Q-Former, the cerebellum and the spinal SNN are trained end to end with the spinal
SNN's fast-sigmoid surrogate gradient, on upstream's loss: L1 between the action chunks of
every refinement pass (:attr:`~neurovla_host.cerebellum.Refinement.all_actions`) and the
recorded chunk, the next ``K = network.timesteps`` recorded actions (normalised,
:meth:`~neurovla_host.mapping.PolicyDataset.episode`) repeated once per pass.

Each sample is one control step ``s`` of an episode, seen exactly as the runtime
(:mod:`neurovla_host.runtime`) sees it (the replay of :mod:`neurovla_host.replay`,
:func:`~neurovla_host.replay.prepare_data`): the cortex's tokens of the camera frame of step
``cortex_every * floor(s / cortex_every)``, the state history of the last ``policy.history``
recorded states (the first state repeated before the episode starts), and between the
passes the write-back of :class:`~neurovla_host.replay.DatasetWriteBack` (un-normalised
actions integrated into the state; it works on detached values, so the loss of the second
pass reaches the first pass's actions only through the shared weights). Only steps whose
chunk lies inside the episode are samples.

The cortex backbone (:class:`~neurovla_host.cortex.TinyVLEncoder`, random weights standing
in for a VLM) is frozen: its hidden states are computed once per cortex frame and cached,
which makes a step about as cheap as the three trained tiers, and eight recorded episodes
are far too few to train a vision transformer from scratch. Upstream fine-tunes its VLM; a
pretrained backbone behind the same interface would be frozen here too.

Everything is seeded: the initialisation by ``policy.seed``, the batch of step ``n`` by
``(train.seed, n)`` alone, so a resumed run draws exactly the batches the uninterrupted run
draws. ``OUT/last.pt`` holds the policy (under ``state_dict``, so
:func:`~neurovla_host.policy.load_policy` reads it), the optimiser state, the step and the
loss curve; ``OUT/policy.pt`` is the bare policy state_dict (with ``--qat``, its spinal SNN
carries the fake-quantised weights, :func:`quantize.fakequant.export_quantized`);
``OUT/metrics.json`` the loss curve and the offline action error on the held-out episodes;
``OUT/checkpoint.json`` the step and the sha256 of the other three.

A checkpoint is one atomic step: all four files are written into a hidden sibling directory
that replaces ``OUT`` as a whole (:func:`spinal_hw.fsutil.atomic_directory`), so a run killed
at any point leaves ``OUT`` entirely at the previous checkpoint or entirely at the new one,
never ``last.pt`` of one step beside ``policy.pt`` of another. ``--resume`` verifies the
files against ``checkpoint.json`` and refuses a directory whose files disagree (one put
together by hand, or written before checkpoints were atomic).
"""

from __future__ import annotations

import copy
import json
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from spinal_hw.config import Config, config_from_dict
from spinal_hw.errors import CheckpointError, ConfigError, DatasetError, OutputError
from spinal_hw.fsutil import (
    atomic_directory,
    check_inputs,
    check_output_dir,
    remove_stale,
    sha256_file,
)

from .mapping import PolicyDataset, check_dataset_dims
from .policy import NeuroVLAPolicy, build_policy
from .replay import DatasetWriteBack, PolicyData, predict, prepare_data

__all__ = ["is_train_output", "load_checkpoint", "offline_error", "train", "with_overrides"]

CHECKPOINT_FORMAT = "spinal-hw-train"
CHECKPOINT_VERSION = 1
#: The files of one checkpoint; :data:`MANIFEST` lists the others with their sha256.
LAST, POLICY, METRICS, MANIFEST = "last.pt", "policy.pt", "metrics.json", "checkpoint.json"


def offline_error(policy: NeuroVLAPolicy, data: PolicyData,
                  spinal: Callable[[Tensor], Tensor] | None = None) -> dict[str, Any]:
    """Open-loop action error on every complete chunk of ``data``'s episodes.

    ``l1`` is the mean absolute error of the final pass's chunk against the recorded chunk
    (normalised units, as the loss), ``l1_first_action`` that of the action the runtime
    executes, ``l1_per_dim`` per action element; ``l1_mean_action`` is the error of always
    predicting the episodes' mean action (a floor any useful policy must beat).
    """
    errors, firsts, targets = [], [], []
    for ep in data.episodes:
        steps = np.arange(ep.steps - data.timesteps + 1)
        chunk = data.chunks(ep, steps)
        final = predict(policy, data, ep, steps, spinal=spinal)[-1]
        errors.append((final - chunk).abs().reshape(-1, chunk.shape[-1]))
        firsts.append((final[:, 0] - chunk[:, 0]).abs())
        targets.append(chunk.reshape(-1, chunk.shape[-1]))
    err, target = torch.cat(errors), torch.cat(targets)
    return {"episodes": [ep.index for ep in data.episodes],
            "chunks": int(sum(len(f) for f in firsts)),
            "l1": float(err.mean()), "l1_first_action": float(torch.cat(firsts).mean()),
            "l1_per_dim": err.mean(0).tolist(),
            "l1_mean_action": float((target - target.mean(0)).abs().mean())}


# ----------------------------------------------------------------------------------------
# checkpoints


def _save_torch(obj: Any, path: Path) -> None:
    """``torch.save`` flushed to disk (the directory rename is durable only over flushed
    files)."""
    with open(path, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())


def _save_json(obj: Any, path: Path) -> None:
    with open(path, "w") as f:
        f.write(json.dumps(obj, indent=2) + "\n")
        f.flush()
        os.fsync(f.fileno())


def is_train_output(path: Path) -> bool:
    """Whether the existing directory ``path`` is a ``train`` output (a checkpoint, or the
    files of one from a version before checkpoints were atomic)."""
    return any((path / name).is_file() for name in (MANIFEST, LAST, METRICS))


def _write_checkpoint(out: Path, files: dict[str, tuple[Callable[[Any, Path], None], Any]],
                      step: int, force: bool, inputs: tuple[Path, ...] = ()) -> None:
    """Write ``files`` (name -> (writer, object)) and the manifest as one atomic step."""

    def fill(tmp: Path) -> None:
        digests = {}
        for name, (write, obj) in files.items():
            write(obj, tmp / name)
            digests[name] = sha256_file(tmp / name)
        # Written last: a directory without it never reached the rename.
        _save_json({"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "step": step,
                    "files": digests}, tmp / MANIFEST)

    atomic_directory(out, fill, owned=is_train_output, force=force,
                     what="a training output directory", inputs=inputs)


def load_checkpoint(out: str | Path) -> dict[str, Any]:
    """The resumable state in ``out/last.pt``, once every file of the checkpoint has been
    verified against ``out/checkpoint.json`` (same step, same sha256).

    Raises
    ------
    CheckpointError
        No checkpoint, an unreadable one, or a torn one (files of different steps or runs);
        one line naming the file.
    """
    out = Path(out)
    last, manifest_path = out / LAST, out / MANIFEST
    if not manifest_path.is_file():
        if not last.exists():
            raise CheckpointError(f"{last}: no checkpoint to resume from (train without "
                                  f"--resume first)")
        raise CheckpointError(f"{manifest_path}: missing, so {out} is not one complete "
                              f"checkpoint (torn, or written before checkpoints were atomic); "
                              f"train afresh with --force")
    try:
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        raise CheckpointError(f"{manifest_path}: not a readable checkpoint manifest") from None
    if not isinstance(manifest, dict):
        manifest = {}
    files = manifest.get("files")
    if manifest.get("format") != CHECKPOINT_FORMAT or not isinstance(files, dict) \
            or set(files) != {LAST, POLICY, METRICS} \
            or not isinstance(manifest.get("step"), int):
        raise CheckpointError(f"{manifest_path}: not a spinal-hw train checkpoint manifest "
                              f"(expected 'format' {CHECKPOINT_FORMAT!r}, 'step' and the "
                              f"sha256 of {LAST}, {POLICY} and {METRICS})")
    step = manifest["step"]
    for name, digest in sorted(files.items()):
        path = out / name
        if not path.is_file():
            raise CheckpointError(f"{path}: missing from the checkpoint of step {step} "
                                  f"({manifest_path}); train afresh with --force")
        if sha256_file(path) != digest:
            raise CheckpointError(f"{path}: differs from the checkpoint of step {step} "
                                  f"({manifest_path}: a torn checkpoint, its files are from "
                                  f"different steps or runs); train afresh with --force")
    try:
        ckpt = torch.load(last, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a corrupt file
        raise CheckpointError(f"{last}: not a readable checkpoint ({type(err).__name__})"
                              ) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{last}: not a spinal-hw train checkpoint (no 'format' "
                              f"{CHECKPOINT_FORMAT!r})")
    for key in ("state_dict", "optimizer", "step", "losses", "config", "dataset"):
        if key not in ckpt:
            raise CheckpointError(f"{last}: missing key '{key}'")
    if ckpt["step"] != step:
        raise CheckpointError(f"{last}: key 'step' is {ckpt['step']}, but {manifest_path} "
                              f"says {step} (a torn checkpoint); train afresh with --force")
    return ckpt


def _first_difference(a: Any, b: Any, where: str) -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            found = _first_difference(a.get(key), b.get(key), f"{where}.{key}" if where
                                      else key)
            if found:
                return found
        return None
    return None if a == b else f"{where} = {a!r}, not {b!r}"


def _resume_config(saved: dict[str, Any], config: Config, path: Path) -> None:
    """Refuse to resume under a config other than the checkpoint's (``train.steps`` may
    grow: a resumed run can be given more steps)."""
    ours = config.to_dict()
    saved = copy.deepcopy(saved)
    saved.setdefault("train", {})["steps"] = ours["train"]["steps"]
    try:
        config_from_dict(saved, str(path))
    except ConfigError:
        raise CheckpointError(f"{path}: key 'config' is not a valid config") from None
    diff = _first_difference(saved, ours, "")
    if diff:
        # `train --resume --seed 5` said "resume under the same config" of a field the
        # config file had not changed: the option that also sets it is named.
        option = next((opt for field_, opt in _OPTION_FIELDS.items()
                       if diff.startswith(f"{field_} = ")), None)
        also = f" (set by {option} or the config)" if option else ""
        raise ConfigError(f"{path} was trained with {diff}{also}: resume under the same "
                          f"config{f' and {option}' if option else ''}")


#: The config fields a train option sets (spinal_hw.cli.policy.Train), by the option.
_OPTION_FIELDS = {"policy.seed": "--seed", "train.seed": "--seed", "train.qat": "--qat"}


# ----------------------------------------------------------------------------------------
# training


def _export(policy: NeuroVLAPolicy, config: Config) -> dict[str, Tensor]:
    """The policy state_dict to ship: with QAT, the spinal SNN's weights on the grid."""
    if not config.train.qat:
        return policy.state_dict()
    from quantize.fakequant import export_quantized

    exported = copy.deepcopy(policy)
    exported.action_model.model = export_quantized(policy.spinal, config.numerics)
    return exported.state_dict()


def _split(dataset: PolicyDataset, config: Config) -> tuple[list[int], list[int]]:
    episodes = [e.index for e in dataset.dataset.episodes]
    n = config.train.holdout_episodes
    if len(episodes) <= n:
        raise DatasetError(f"{dataset.dataset.root / 'meta' / 'episodes.jsonl'}: "
                           f"{len(episodes)} episodes leave none to train on with "
                           f"train.holdout_episodes = {n}")
    return (episodes[:len(episodes) - n], episodes[len(episodes) - n:])


def train(config: Config, dataset: PolicyDataset, out: str | Path, *, resume: bool = False,
          config_source: str = "config", progress: bool = True,
          data: tuple[PolicyData, PolicyData | None] | None = None,
          on_step: Callable[[int, float], None] | None = None,
          force: bool = False, inputs: Iterable[str | Path | None] = ()) -> dict[str, Any]:
    """Behaviour-clone a policy of ``config`` on ``dataset``; see the module docstring.

    Parameters
    ----------
    config : Config
        ``train`` gives the hyper-parameters (validated by
        :class:`~spinal_hw.config.TrainConfig`), ``policy.seed`` the initialisation.
    dataset : PolicyDataset
    out : path
        Output directory (``last.pt``, ``policy.pt``, ``metrics.json``,
        ``checkpoint.json``), replaced as a whole at every checkpoint.
    resume : bool
        Continue from the checkpoint in ``out`` (optimiser state and step), verified first
        (:func:`load_checkpoint`); without it an existing checkpoint is refused rather than
        overwritten (unless ``force``).
    config_source : str
        How the config is named in messages.
    progress : bool
        Show a tqdm progress bar on stderr.
    data : (PolicyData, PolicyData or None), optional
        Training and held-out data already prepared for this policy (tests share it).
    on_step : callable, optional
        Called with ``(step, loss)`` after every optimiser step (a raise here interrupts
        training as a signal would: the last checkpoint stays).
    force : bool
        Without ``resume``: start afresh in an ``out`` that holds a checkpoint or anything
        else (replaced at the first checkpoint).
    inputs : iterable of str, Path or None
        Other files the caller read (the config file, the mapping): like the dataset's
        directory, ``out`` must not be one nor hold one, ``force`` or not.

    Returns
    -------
    dict
        The summary also written to ``out/metrics.json``.

    Raises
    ------
    CheckpointError
        ``resume`` without a complete checkpoint in ``out`` (missing, unreadable, torn).
    OutputError
        Without ``resume`` or ``force``: ``out`` holds a checkpoint, or is a non-empty
        directory that is not a training output, or is not a directory. Always: ``out`` is
        or holds the dataset or one of ``inputs`` (each checkpoint replaces ``out`` whole).
    """
    from tqdm import tqdm

    check_dataset_dims(dataset, config, config_source)
    tc = config.train
    out = Path(out)
    last = out / LAST
    inputs = (Path(dataset.dataset.root), *(Path(p) for p in inputs if p is not None))
    check_inputs(out, inputs, owned=is_train_output)
    # A run killed between moving the previous checkpoint aside and renaming the new one in
    # left it as a hidden sibling: put it back before looking for it.
    remove_stale(out)
    ckpt = None
    if resume:
        ckpt = load_checkpoint(out)
        _resume_config(ckpt["config"], config, last)
        if ckpt["dataset"] != str(Path(dataset.dataset.root).resolve()):
            raise ConfigError(f"{last} was trained on {ckpt['dataset']}, not "
                              f"{Path(dataset.dataset.root).resolve()}")
    else:
        if out.is_dir() and is_train_output(out) and not force:
            raise OutputError(f"{out}: holds a training checkpoint ({LAST} exists): pass "
                              f"--resume to continue it, --force to start afresh, or choose "
                              f"another --out")
        check_output_dir(out, owned=is_train_output, force=force,
                         what="a training output directory")
    torch.set_num_threads(tc.threads)
    policy = build_policy(config)
    if ckpt is not None:
        try:
            policy.load_state_dict(ckpt["state_dict"], strict=True)
        except RuntimeError:
            raise CheckpointError(f"{last}: key 'state_dict' does not fit a policy of "
                                  f"{config_source}") from None
    train_eps, held_eps = _split(dataset, config)
    if data is None:
        data = (prepare_data(policy, dataset, train_eps, config),
                prepare_data(policy, dataset, held_eps, config) if held_eps else None)
    train_data, held = data
    train_eps = [e.index for e in train_data.episodes]
    held_eps = [e.index for e in held.episodes] if held is not None else []
    for p in policy.vlm.parameters():
        p.requires_grad_(False)
    params = [p for p in policy.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=tc.lr, weight_decay=tc.weight_decay)
    start, losses = 0, []
    if ckpt is not None:
        opt.load_state_dict(ckpt["optimizer"])
        start, losses = int(ckpt["step"]), list(ckpt["losses"])
        if start > tc.steps:
            raise ConfigError(f"{last} is at step {start}, beyond train.steps = {tc.steps}")
    spinal = None
    if tc.qat:
        from quantize.fakequant import FakeQuantSpinal

        spinal = FakeQuantSpinal(policy.spinal, config.numerics)
    write_back = DatasetWriteBack(dataset)
    held_before = (ckpt or {}).get("held_out_before")
    if held_before is None and held is not None:
        held_before = offline_error(policy, held, spinal)
    policy.train()
    elapsed = float((ckpt or {}).get("train_seconds", 0.0))

    def checkpoint(step: int) -> dict[str, Any]:
        summary = {
            "format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "step": step,
            "steps": tc.steps, "seed": tc.seed, "policy_seed": config.policy.seed,
            "qat": tc.qat, "dataset": str(Path(dataset.dataset.root).resolve()),
            "train_episodes": train_eps, "held_out_episodes": held_eps,
            "samples": len(train_data.samples), "batch_size": tc.batch_size,
            "train_seconds": elapsed, "steps_per_s": (step - start) / max(run_s, 1e-9),
            "loss_first": losses[0] if losses else None,
            "loss_last": losses[-1] if losses else None,
            "loss_first_50_mean": float(np.mean(losses[:50])) if losses else None,
            "loss_last_50_mean": float(np.mean(losses[-50:])) if losses else None,
            "held_out_before": held_before, "held_out": None,
        }
        if held is not None:
            policy.eval()
            summary["held_out"] = offline_error(policy, held, spinal)
            policy.train()
        state = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
                 "state_dict": policy.state_dict(), "optimizer": opt.state_dict(),
                 "step": step, "losses": losses, "config": config.to_dict(),
                 "dataset": summary["dataset"], "held_out_before": held_before,
                 "train_seconds": elapsed}
        _write_checkpoint(out, {LAST: (_save_torch, state),
                                POLICY: (_save_torch, _export(policy, config)),
                                METRICS: (_save_json, {**summary, "losses": losses})},
                          step, force, inputs)
        return summary

    bar = tqdm(total=tc.steps, initial=start, disable=not progress, desc="train",
               unit="step", dynamic_ncols=True)
    t0 = time.perf_counter()
    run_s = 0.0
    summary = None
    try:
        for step in range(start, tc.steps):
            rows = np.random.default_rng([tc.seed, step]).integers(
                0, len(train_data.samples), tc.batch_size)
            memory, mask, hist, chunk = train_data.batch(rows)
            for group in opt.param_groups:
                group["lr"] = tc.lr * min(1.0, (step + 1) / max(tc.warmup_steps, 1))
            tokens = policy.layer_qformer(memory, mask)
            refined = policy.act(tokens, hist, spinal, write_back)
            target = chunk.repeat(1, len(refined.actions), 1)
            loss = (refined.all_actions - target).abs().mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if tc.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(params, tc.grad_clip)
            opt.step()
            losses.append(float(loss.detach()))
            bar.update(1)
            bar.set_postfix(loss=f"{losses[-1]:.4f}")
            now = time.perf_counter()
            run_s, elapsed = now - t0, elapsed + (now - t0 - run_s)
            if on_step is not None:
                on_step(step + 1, losses[-1])
            if (step + 1) % tc.checkpoint_every == 0 or step + 1 == tc.steps:
                summary = checkpoint(step + 1)
    finally:
        bar.close()
    if summary is None:  # resumed at the last step: nothing left to run
        summary = checkpoint(tc.steps)
    policy.eval()
    return summary


def with_overrides(config: Config, steps: int | None, seed: int | None, qat: bool) -> Config:
    """``config`` with the command line's ``--steps``, ``--seed`` (the batch order and the
    initialisation, ``policy.seed``) and ``--qat``."""
    t, p = config.train, config.policy
    if steps is not None:
        t = replace(t, steps=steps)
    if seed is not None:
        t, p = replace(t, seed=seed), replace(p, seed=seed)
    if qat:
        t = replace(t, qat=True)
    return replace(config, train=t, policy=p)
