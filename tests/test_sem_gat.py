"""Sem-GAT: permutation invariance, batched Monte Carlo, a tiny model that learns a toy plan, and the
shipped weights matching the default training recipe."""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np
import pytest
import torch

from conftest import centreline_plan
from f3dsg.corruption import corrupt
from f3dsg.evaluate.benchmark import benchmark_sem_gat
from f3dsg.floorplan import derive_scene
from f3dsg.graph import build_proximity_graph, pair_labels
from f3dsg.models import SemGAT
from f3dsg.models.loading import SEM_GAT_WEIGHTS, load_checkpoint, load_sem_gat
from f3dsg.models.mc_dropout import MCLinear, MonteCarlo
from f3dsg.scene import Plane, Scene
from f3dsg.training.sem_gat import SemGATTraining


def _toy_scene(seed=0):
    outline = [((0, 0), (12, 0)), ((12, 0), (12, 6)), ((12, 6), (0, 6)), ((0, 6), (0, 0))]
    inner = [((0, 2), (12, 2)), ((4, 2), (4, 6)), ((8, 2), (8, 6))]
    return corrupt(derive_scene(centreline_plan(outline + inner)), "frontend", seed=seed)


def _forward(model, g):
    return model(g.x, g.edge_index, g.edge_attr, g.pair_edges)


def test_renumbering_planes_does_not_change_predictions():
    torch.manual_seed(0)
    model = SemGAT().eval()
    scene = _toy_scene()
    g = build_proximity_graph(scene)
    order = np.random.default_rng(1).permutation(len(scene.planes))
    renumbered = Scene(
        tuple(
            Plane(100 + k, **{f: getattr(scene.planes[i], f) for f in ("centroid", "normal", "length")})
            for k, i in enumerate(order)
        )
    )
    g2 = build_proximity_graph(renumbered)
    with torch.no_grad():
        p1, p2 = _forward(model, g), _forward(model, g2)
    # map each pair of the renumbered graph back to the original plane indices
    back = order[g2.pair_index.numpy()]
    key1 = {tuple(sorted(p)): k for k, p in enumerate(g.pair_index.numpy().T)}
    index = [key1[tuple(sorted(p))] for p in back.T]
    assert len(index) == p1.shape[0]
    assert torch.allclose(p1[index], p2, atol=1e-5)


def test_batched_monte_carlo_equals_separate_seeded_passes():
    torch.manual_seed(0)
    model = SemGAT(dropout=0.2)
    g = build_proximity_graph(_toy_scene())
    batched = model.monte_carlo_probabilities(g, passes=10, seed=7)
    separate = torch.cat([model.monte_carlo_probabilities(g, passes=1, seed=7 + m) for m in range(10)])
    in_four_batches = model.monte_carlo_probabilities(g, passes=10, seed=7, batch_rows=3 * g.edge_index.shape[1])
    assert batched.shape == (10, g.pair_edges.shape[1], 3)
    assert torch.allclose(batched, separate, atol=1e-6)
    assert torch.allclose(in_four_batches, batched, atol=1e-6)  # copies 3 + 3 + 2 + 2, seeded as in one batch
    assert not torch.allclose(batched[0], batched[1])  # dropout really is on
    assert model.training  # the training flag is restored


def test_mc_linear_masks_weight_columns_exactly_like_inputs():
    # pass m of a thinned network: the same input units dropped for every row, scaled by 1 / (1 - p)
    torch.manual_seed(0)
    monte_carlo = MonteCarlo()
    layer = MCLinear(6, 4, 0.5, monte_carlo)
    x = torch.randn(3 * 5, 6)  # 3 copies of 5 rows
    monte_carlo.start(3, seed=11)
    masks = monte_carlo.scaled_masks(layer, 6, 0.5, x.dtype)
    monte_carlo.start(3, seed=11)
    out = layer(x)
    monte_carlo.stop()
    expected = torch.nn.functional.linear(x.view(3, 5, 6) * masks[:, None, :], layer.weight, layer.bias).view(15, 4)
    assert set(masks.unique().tolist()) == {0.0, 2.0}
    assert torch.allclose(out, expected, atol=1e-6)
    assert torch.equal(layer.eval()(x), torch.nn.functional.linear(x, layer.weight, layer.bias))  # off outside MC


def test_replacing_a_library_linear_keeps_its_weight_and_the_random_stream():
    # the attention's edge projection becomes an MCLinear: same parameter, no draw, so seeded training is unchanged
    monte_carlo = MonteCarlo()
    projection = SemGAT().hops[0].attention.lin_edge
    inner = torch.nn.Linear(6, 4, bias=False)
    state = torch.get_rng_state()
    layer = MCLinear.replacing(inner, 0.5, monte_carlo)
    assert torch.equal(torch.get_rng_state(), state)
    assert isinstance(projection, MCLinear) and projection.bias is None
    assert layer.weight is inner.weight and layer.bias is None
    x = torch.randn(3 * 5, 6)
    monte_carlo.start(3, seed=2)
    masks = monte_carlo.scaled_masks(layer, 6, 0.5, x.dtype)
    monte_carlo.start(3, seed=2)
    out = layer(x)
    monte_carlo.stop()
    assert torch.allclose(out, (x.view(3, 5, 6) * masks[:, None, :] @ inner.weight.t()).view(15, 4), atol=1e-6)


def test_gathered_edge_layer_equals_the_layer_on_the_built_edge_input():
    # each pass multiplies node states once per node and gathers the products: the same as building [v_src, e, v_dst]
    torch.manual_seed(0)
    monte_carlo = MonteCarlo()
    layer = MCLinear(2 * 3 + 4, 5, 0.5, monte_carlo)
    copies, n, e = 3, 6, 8
    nodes, edges = torch.randn(copies * n, 3), torch.randn(copies * e, 4)
    offsets = (torch.arange(copies) * n).repeat_interleave(e)  # every edge reads nodes of its own copy
    src, dst = torch.randint(0, n, (copies * e,)) + offsets, torch.randint(0, n, (copies * e,)) + offsets
    built = torch.cat([nodes[src], edges, nodes[dst]], dim=1)
    for dtype, atol in ((torch.float32, 1e-5), (torch.bfloat16, 0.0)):
        layer.to(dtype)
        monte_carlo.start(copies, seed=5)
        expected = layer(built.to(dtype))
        monte_carlo.start(copies, seed=5)
        out = layer.gathered(nodes.to(dtype), edges.to(dtype), src, dst)
        monte_carlo.stop()
        assert out.shape == (copies * e, 5) and torch.allclose(out.float(), expected.float(), atol=atol)
    layer.float().eval()
    assert torch.allclose(layer.gathered(nodes, edges, src, dst), layer(built), atol=1e-5)  # outside MC: no mask
    layer.train()
    torch.manual_seed(1)
    dropped = layer.gathered(nodes, edges, src, dst)
    torch.manual_seed(1)
    assert torch.equal(dropped, layer(built))  # in training, dropout per element: the built input


def test_edge_states_updated_in_blocks_are_the_same(monkeypatch):
    graph, model = build_proximity_graph(_toy_scene()), load_sem_gat()
    whole = model.monte_carlo_probabilities(graph, passes=10, seed=4, sampled="decoder")
    monkeypatch.setattr("f3dsg.models.sem_gat.EDGE_BLOCK", 7)  # the hops' edges a few at a time
    assert (model.monte_carlo_probabilities(graph, passes=10, seed=4, sampled="decoder") - whole).abs().max() < 1e-6
    assert graph.edge_index.shape[1] > 7


def test_a_layer_over_copies_of_one_input_equals_the_layer_on_the_repeated_input():
    # the decoder's passes read the same pair states: one product with the copies' weights side by side
    torch.manual_seed(0)
    monte_carlo = MonteCarlo()
    rows = torch.randn(7, 6)
    for p, bias in ((0.5, True), (0.5, False), (0.0, True)):
        layer = MCLinear(6, 4, p, monte_carlo, bias=bias)
        monte_carlo.start(3, seed=2)
        expected = layer(rows.repeat(3, 1))
        monte_carlo.start(3, seed=2)
        out = layer.over_copies(rows)
        monte_carlo.start(3, seed=2)
        shared = layer.over_copies(rows, rows @ layer.weight.t())  # the unthinned product, given once for all batches
        monte_carlo.stop()
        assert out.shape == (21, 4) and torch.allclose(out, expected, atol=1e-6) and torch.equal(out, shared)
        assert p == 0.0 or not torch.allclose(out[:7], out[7:14])  # the copies' masks differ


def test_bfloat16_drops_the_same_units_and_agrees_with_float32():
    monte_carlo = MonteCarlo()
    monte_carlo.start(4, seed=3)
    full = monte_carlo.scaled_masks(None, 48, 0.1, torch.float32)
    monte_carlo.start(4, seed=3)
    half = monte_carlo.scaled_masks(None, 48, 0.1, torch.bfloat16)
    assert half.dtype == torch.bfloat16 and torch.equal(half.float() == 0, full == 0)
    g = build_proximity_graph(_toy_scene())
    p32 = load_sem_gat().monte_carlo_probabilities(g, passes=10, seed=5)
    p16 = load_sem_gat(bfloat16=True).monte_carlo_probabilities(g, passes=10, seed=5)
    assert p16.dtype == torch.float32 and p16.shape == p32.shape
    mean32, mean16 = p32.mean(0), p16.mean(0)
    assert (mean32 - mean16).abs().max() < 0.05
    assert (mean32.argmax(1) == mean16.argmax(1)).float().mean() > 0.99
    timed = benchmark_sem_gat(sizes=(30, 200), repeat=1, model=load_sem_gat(bfloat16=True))
    small, large = timed.rows
    assert timed.dtype == "bfloat16" and "Sem-GAT (bfloat16)" in str(timed) and small.batched_ms > 0
    assert small.forwards == 1 and small.one_forward_ms == small.batched_ms
    assert large.forwards > 1 and large.one_forward_ms > 0
    assert f"in {large.forwards} forwards (one forward of all passes" in str(timed)


def test_weights_from_before_the_pooling_and_input_dropout_settings_load_as_trained(tmp_path):
    torch.manual_seed(0)
    model = SemGAT(aggregation="add", input_dropout=0.2, dropout=0.2)
    config = {k: v for k, v in model.config.items() if k not in ("aggregation", "input_dropout")}
    torch.save({"config": config, "state_dict": model.state_dict()}, tmp_path / "old.pt")
    old = load_sem_gat(tmp_path / "old.pt")
    assert old.hops[0].attention.aggr == "add"
    assert old.encode_edges[0].p == old.encode_nodes[0].p == 0.2  # they dropped inputs at the hidden rate
    shipped = load_sem_gat()
    assert shipped.config["aggregation"] == "max" and shipped.config["input_dropout"] == 0.0  # said by the file itself


def test_monte_carlo_keeps_the_raw_features_whole_and_still_varies_the_passes():
    torch.manual_seed(0)
    model = SemGAT()
    g = build_proximity_graph(_toy_scene())
    outputs = {}
    for name in ("encode_edges", "encode_nodes", "decode"):
        getattr(model, name).register_forward_hook(lambda module, args, out, name=name: outputs.__setitem__(name, out))
    model.monte_carlo_probabilities(g, passes=3, seed=2)
    for name, rows in (("encode_edges", g.num_edges), ("encode_nodes", g.num_nodes)):
        copies = outputs[name].view(3, rows, -1)
        assert torch.equal(copies[0], copies[1]) and torch.equal(copies[0], copies[2]), name
    logits = outputs["decode"].view(3, g.pair_edges.shape[1], 3)
    assert not torch.allclose(logits[0], logits[1])


def test_tiny_model_learns_a_toy_plan():
    torch.manual_seed(0)
    graphs = []
    for seed in range(6):
        scene = _toy_scene(seed)
        g = build_proximity_graph(scene)
        g.y = pair_labels(g, scene)
        graphs.append(g)
    model = SemGAT(hidden_nodes=16, hidden_edges=16, heads=2, decoder=(32,), dropout=0.0)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-2)
    for _ in range(60):
        for g in graphs[:5]:
            optimiser.zero_grad()
            torch.nn.functional.cross_entropy(_forward(model, g), g.y).backward()
            optimiser.step()
    test = graphs[5]
    with torch.no_grad():
        accuracy = (_forward(model.eval(), test).argmax(1) == test.y).float().mean().item()
    assert accuracy > 0.9


def test_shipped_weights_come_from_their_recipe_on_the_default_architecture():
    """The shipped file must record exactly the settings of `f3dsg train sem-gat --start W --r2v-runs 600`
    (``thick_walls_sem_gat`` with ``SHIPPED_R2V_RUNS``), and so must its start (the same recipe on the robot runs of
    the front end before its merge of short planes, from the thick-wall weights), or the commands of
    docs/method.md §5 no longer reproduce it."""
    from f3dsg.training.reproduce import SHIPPED_R2V_RUNS, thick_walls_sem_gat, with_r2v_runs

    def recorded(training: dict) -> dict:
        return {"r2v_scale_range": None, **training}  # saved before the setting existed: plans as estimated

    checkpoint = load_checkpoint(SEM_GAT_WEIGHTS)
    start = checkpoint["training"]["start"]
    assert recorded(checkpoint["training"]) == asdict(with_r2v_runs(thick_walls_sem_gat(start), SHIPPED_R2V_RUNS))
    before = recorded(checkpoint["history"]["start_training"])
    assert before == asdict(with_r2v_runs(thick_walls_sem_gat(before["start"]), SHIPPED_R2V_RUNS))
    assert checkpoint["config"] == SemGAT().config


def test_a_checkpoint_records_the_ground_truth_version_its_labels_came_from(tmp_path):
    from f3dsg.floorplan.ground_truth import GROUND_TRUTH_VERSION
    from f3dsg.models.loading import save_checkpoint

    path = save_checkpoint(SemGAT(), tmp_path / "s.pt", {}, {})
    assert (
        load_checkpoint(path)["ground_truth"]
        == GROUND_TRUTH_VERSION
        == load_checkpoint(SEM_GAT_WEIGHTS)["ground_truth"]
    )


def test_training_on_from_weights_keeps_them_unless_an_epoch_scores_better(tmp_path):
    """A start that no epoch beats on validation is what comes back (here a rate of 0 leaves every epoch level)."""
    from f3dsg.models.loading import save_checkpoint
    from f3dsg.training.reproduce import report_sem_gat
    from f3dsg.training.sem_gat import train_sem_gat

    torch.manual_seed(3)
    start = save_checkpoint(SemGAT(), tmp_path / "start.pt", {"seed": 3}, {})
    settings = SemGATTraining(
        synthetic_train_per_environment=1,
        synthetic_train_extra={},
        synthetic_val_per_environment=1,
        r2v_train=0,
        r2v_val=0,
        robot_runs=None,
        epochs=1,
        patience=1,
        learning_rate=0.0,
        start=str(start),
    )
    model, history = train_sem_gat(settings, progress=False)
    assert history["best_epoch"] == -1 and history["start_training"] == {"seed": 3}
    assert history["best_val_score"] == history["start_val_score"] == history["val_score"][0]
    kept = load_sem_gat(start).state_dict()
    assert all(torch.equal(kept[name], value) for name, value in model.state_dict().items())
    report = report_sem_gat(model, history, asdict(settings), "f3dsg train sem-gat --start start.pt", tmp_path, 1, 0)
    assert "the start kept (no epoch of 1 beat its validation score)" in report.read_text()


def test_a_schedule_that_cannot_train_is_refused():
    from f3dsg.errors import InvalidInputError
    from f3dsg.training.met_gnn import MetGNNTraining

    for make, message in (
        (lambda: SemGATTraining(epochs=0), "epochs must be a positive integer, got 0"),
        (lambda: SemGATTraining(patience=2.5), "patience must be"),
        (lambda: SemGATTraining(r2v_scale_range=(1.6, 0.8)), "r2v_scale_range must be a range 0 < low <= high"),
        (lambda: SemGATTraining(r2v_scale_range=(0.0, 1.6)), "r2v_scale_range must be a range"),
        (lambda: SemGATTraining(r2v_scale_range=(0.8, math.inf)), "r2v_scale_range must be a range"),
        (lambda: MetGNNTraining(batch_size=0), "batch_size must be"),
        (lambda: MetGNNTraining(huber_delta={"room": 0.0}), "huber_delta of the room model must be positive"),
        (lambda: MetGNNTraining(huber_delta={"wall": math.nan}), "huber_delta of the wall model must be positive"),
        (lambda: MetGNNTraining(huber_delta={"wall": "0.25"}), "huber_delta of the wall model must be positive"),
        (lambda: MetGNNTraining(huber_delta={"rooms": 0.25}), "unknown concept kind 'rooms'"),
        (lambda: MetGNNTraining(models={"walls": {}}), "unknown concept kind 'walls'"),
    ):
        with pytest.raises(InvalidInputError, match=message):
            make()
