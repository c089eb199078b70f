"""Training runs end to end: train, save the weights, test, write the report (what ``f3dsg train`` runs).

A notebook user calls ``reproduce_sem_gat(SemGATTraining())`` or ``reproduce_met_gnn(quick_met_gnn())``; the
``quick_*`` presets are the seconds-long smoke runs of ``f3dsg train --quick``. The report writers live in
``f3dsg.evaluate``, a layer above training, so they are imported where they are used.
"""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path

from f3dsg.datasets import RobotRunData
from f3dsg.evaluate import TEST_PLANS
from f3dsg.training.met_gnn import MetGNNTraining
from f3dsg.training.sem_gat import SemGATTraining
from f3dsg.training.sghsgnn import SghsGnnTraining


def _smoke_run(recipe, seed: int, epochs: int, **extra):
    """A recipe cut to a smoke run: two plans per environment, one for validation, no R2V, no robot runs, and
    ``epochs`` epochs of patience as many."""
    return recipe(
        seed=seed,
        synthetic_train_per_environment=2,
        synthetic_val_per_environment=1,
        r2v_train=0,
        r2v_val=0,
        robot_runs=None,
        epochs=epochs,
        patience=epochs,
        **extra,
    )


def quick_sem_gat(seed: int = 0) -> SemGATTraining:
    """A smoke run of Sem-GAT: two epochs, no extra plans of the hard environments."""
    return _smoke_run(SemGATTraining, seed, 2, synthetic_train_extra={})


def quick_met_gnn(seed: int = 0) -> MetGNNTraining:
    """A smoke run of the Met-GNNs: three epochs."""
    return _smoke_run(MetGNNTraining, seed, 3)


def quick_sghsgnn(seed: int = 0) -> SghsGnnTraining:
    """A smoke run of SghsGnn's classifiers: two epochs."""
    return _smoke_run(SghsGnnTraining, seed, 2)


def thick_walls_sem_gat(start: str | Path, seed: int = 0) -> SemGATTraining:
    """Sem-GAT at ``start`` trained on for a short schedule with half the R2V training plans and all the validation
    plans also at walls 0.05–0.6 m thick (``datasets.R2V_WALL_RANGE``; having seen R2V's 0.12 m alone, it took two
    faces 0.4 m apart for a wall in two cases of three): the recipe of the shipped weights, from the ones before."""
    return SemGATTraining(
        seed=seed,
        start=str(start),
        thick_r2v_train=THICK_R2V_TRAIN,
        thick_r2v_val=None,
        epochs=THICK_WALL_EPOCHS,
        patience=THICK_WALL_EPOCHS,
        learning_rate=THICK_WALL_LEARNING_RATE,
    )


SHIPPED_R2V_RUNS = 600
"""R2V training plans driven as robot runs in the shipped Sem-GAT's last training (``--r2v-runs``), on from the
thick-wall weights: a front end's R2V maps were the set those found hardest (docs/method.md §5)."""


def with_r2v_runs(settings: SemGATTraining, runs: int) -> SemGATTraining:
    """``settings`` with ``runs`` R2V training plans driven as robot runs (``RobotRunData.r2v_train``)."""
    return replace(settings, robot_runs=replace(settings.robot_runs, r2v_train=runs))


THICK_R2V_TRAIN = 500
THICK_WALL_EPOCHS = 8
THICK_WALL_LEARNING_RATE = 5e-4
"""A sixth of the first schedule's starting rate: the weights move to thick walls, not away from thin ones (at
10⁻³ the first epoch lost R2V's thin walls, 0.951 → 0.930 validation IoU)."""


def reproduce_sem_gat(
    settings: SemGATTraining, weights: str | Path, report: str | Path, command: str, quick: bool = False
) -> Path:
    """Train Sem-GAT, write its weights at ``weights`` and its test report in ``report`` (``command``: the line that
    reproduces it); ``quick`` tests on one plan per environment and no R2V. Returns the report's path."""
    from f3dsg.evaluate.sem_gat_report import selected_weights
    from f3dsg.models.loading import save_checkpoint
    from f3dsg.training.sem_gat import train_sem_gat

    model, history = train_sem_gat(settings)
    print(f"{selected_weights(history)}, validation mean F1 {history['best_val_score']:.3f}")
    print(f"wrote {save_checkpoint(model, weights, asdict(settings), history)}")
    return report_sem_gat(model, history, asdict(settings), command, report, *_test_plans(quick))


def _test_plans(quick: bool) -> tuple[int, int | None]:
    """Test plans per environment and R2V test plans of a report: ``TEST_PLANS`` and the whole R2V split, or for a
    smoke run one plan per environment and no R2V."""
    return (1, 0) if quick else (TEST_PLANS, None)


def report_sem_gat(
    model, history: dict, settings: dict, command: str, report: str | Path, per_environment: int, r2v: int | None
) -> Path:
    """Test a trained Sem-GAT on ``per_environment`` test plans of each environment and ``r2v`` R2V test plans
    (None: all) and write its report in ``report`` (``history`` and ``settings``: its training's, as its
    checkpoint keeps them)."""
    from f3dsg.evaluate.sem_gat_report import evaluate_test_sets, write_report
    from f3dsg.training.sem_gat import sem_gat_test_sets

    test_sets = sem_gat_test_sets(per_environment, settings["k"], r2v_limit=r2v)
    results = evaluate_test_sets(model, test_sets)
    for name, m in results.items():
        print(
            f"  {name:14s} F1 same-room {m['same-room']['f1']:.3f}  same-wall {m['same-wall']['f1']:.3f}  "
            f"ECE {m['ece']:.3f}"
        )
    return write_report(results, history, settings, command, report)


def reproduce_met_gnn(
    settings: MetGNNTraining, folder: str | Path, report: str | Path, command: str, quick: bool = False
) -> Path:
    """Train the room and the wall Met-GNN, write ``met_gnn_{kind}.pt`` in ``folder`` and the test report in
    ``report``; ``quick`` tests on one plan per environment and no R2V. Returns the report's path."""
    from f3dsg.datasets import community_set
    from f3dsg.models.loading import save_checkpoint
    from f3dsg.scene import CONCEPT_KINDS
    from f3dsg.training import training_scenes
    from f3dsg.training.met_gnn import train_met_gnn

    train, val = training_scenes(settings)
    models, histories = {}, {}
    for kind in CONCEPT_KINDS:
        models[kind], histories[kind] = train_met_gnn(
            kind, community_set(train, kind, settings.fault_rate, settings.seed), community_set(val, kind), settings
        )
        history = histories[kind]
        print(f"{kind}: best epoch {history['best_epoch'] + 1}, validation RMSE {history['best_val_rmse']:.3f} m")
        path = save_checkpoint(models[kind], Path(folder) / f"met_gnn_{kind}.pt", asdict(settings), history, kind=kind)
        print(f"wrote {path}")
    return report_met_gnn(models, histories, asdict(settings), command, report, *_test_plans(quick))


def report_met_gnn(
    models: dict,
    histories: dict,
    settings: dict,
    command: str,
    report: str | Path,
    per_environment: int,
    r2v: int | None,
) -> Path:
    """Test the room and wall Met-GNNs ``models`` (by kind) and write their report in ``report``."""
    from f3dsg.datasets import community_set, r2v_scenes, synthetic_scenes
    from f3dsg.evaluate.met_gnn_report import centroid_metrics, write_met_gnn_report

    test = synthetic_scenes("test", per_environment) + r2v_scenes("test", limit=r2v)
    results = {kind: centroid_metrics(model, community_set(test, kind)) for kind, model in models.items()}
    faulted = centroid_metrics(models["room"], community_set(test, "room", fault_rate=1.0, seed=settings["seed"]))
    for kind, result in results.items():
        print("\n".join(f"  {kind} {line}" for line in str(result).splitlines()))
    return write_met_gnn_report(results, faulted, histories, settings, command, report)


def reproduce_sghsgnn(
    settings: SghsGnnTraining, folder: str | Path, report: str | Path, command: str, quick: bool = False
) -> Path:
    """Train SghsGnn's same-room and same-wall classifiers, write ``sghsgnn_{kind}.pt`` in ``folder`` and the test
    report in ``report``; ``quick`` tests on one plan per environment and no R2V. Returns the report's path."""
    from f3dsg.models.loading import save_checkpoint
    from f3dsg.training.sghsgnn import train_sghsgnn

    models, histories = {}, {}
    for kind, (model, history) in train_sghsgnn(settings).items():
        models[kind], histories[kind] = model, history
        path = save_checkpoint(model, Path(folder) / f"sghsgnn_{kind}.pt", asdict(settings), history, kind=kind)
        print(f"same-{kind}: best epoch {history['best_epoch'] + 1}, validation F1 {history['best_val_f1']:.3f}")
        print(f"wrote {path}")
    return report_sghsgnn(models, histories, asdict(settings), command, report, *_test_plans(quick))


def report_sghsgnn(
    models: dict,
    histories: dict,
    settings: dict,
    command: str,
    report: str | Path,
    per_environment: int,
    r2v: int | None,
) -> Path:
    """Test SghsGnn's classifiers ``models`` (by kind) and write their report in ``report``."""
    from f3dsg.datasets import LabelledScene, scene_sets
    from f3dsg.evaluate.sghsgnn_report import write_sghsgnn_report
    from f3dsg.training.sghsgnn import pair_f1, sghsgnn_graphs

    results = {}
    for name, scenes in scene_sets("test", per_environment, r2v_limit=r2v, progress=False).items():
        graphs = sghsgnn_graphs([LabelledScene(name, s) for s in scenes])
        results[name] = {kind: pair_f1(model, graphs, kind) for kind, model in models.items()}
        print(f"  {name:14s} " + "  ".join(f"same-{k} F1 {r['f1']:.3f}" for k, r in results[name].items()))
    return write_sghsgnn_report(results, histories, settings, command, report)


def report_shipped(model: str, report: str | Path, per_environment: int = TEST_PLANS, r2v: int | None = None) -> Path:
    """The test report of the shipped weights of ``model`` (``sem-gat``, ``met-gnn`` or ``sghsgnn``), with the
    training settings and history their checkpoints keep: what ``f3dsg train`` writes, without the training."""
    from f3dsg.models import loading
    from f3dsg.scene import CONCEPT_KINDS

    command = f"f3dsg train {model}"
    if model == "sem-gat":
        checkpoint = loading.load_checkpoint(loading.SEM_GAT_WEIGHTS)
        start, runs = checkpoint["training"].get("start"), checkpoint["training"]["robot_runs"]["r2v_train"]
        command += "" if start is None else f" --start {Path(start).name}"  # the folder was the training machine's
        command += "" if runs == RobotRunData.r2v_train else f" --r2v-runs {runs}"
        command += " --scaled-r2v" if checkpoint["training"].get("r2v_scale_range") else ""
    if (per_environment, r2v) != (TEST_PLANS, None):  # not the shipped tables: say how these were made
        command += f"`; these tables: `f3dsg report {model} --per-environment {per_environment}"
        command += "" if r2v is None else f" --r2v {r2v}"
    if model == "sem-gat":
        weights = loading.load_sem_gat()
        return report_sem_gat(
            weights, checkpoint["history"], checkpoint["training"], command, report, per_environment, r2v
        )
    load, path = {
        "met-gnn": (loading.load_met_gnn, loading.met_gnn_weights),
        "sghsgnn": (loading.load_sghsgnn, loading.sghsgnn_weights),
    }[model]
    checkpoints = {kind: loading.load_checkpoint(path(kind)) for kind in CONCEPT_KINDS}
    models = {kind: load(kind) for kind in CONCEPT_KINDS}
    histories = {kind: c["history"] for kind, c in checkpoints.items()}
    write = report_met_gnn if model == "met-gnn" else report_sghsgnn
    return write(models, histories, checkpoints["room"]["training"], command, report, per_environment, r2v)
