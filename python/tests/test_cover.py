"""Covers from Python against the command-line program (the same dict),
networkx input and bad input."""

import json

import numpy as np
import pytest

import cbdo
from conftest import GRIDS, grid, read_json


@pytest.mark.parametrize("case,args", [
    ("case118", {}),
    ("case57", {"strategy": "pair-merge", "restarts": 2, "seed": 3}),
    ("case30", {"prune": True, "objective": "total"}),
    ("case14", {"strategy": "exact", "objective": "max"}),
])
def test_cover_is_the_clis_json(cli, tmp_path, case, args):
    phys, comm = grid(case)
    flags = []
    for k, v in args.items():
        flag = "--" + k.replace("_", "-")
        flags += [flag] if v is True else [flag, v]
    out = tmp_path / "cover.json"
    code, _, err = cli("cover", "--physical", phys, "--comm", comm, "--json", out, *flags)
    assert code == 0, err
    want = read_json(out)
    got = cbdo.cover(phys, comm, **args)
    assert got == want
    assert got["valid"] and got["sets"]


def test_the_paper_cover_is_the_independent_implementations():
    phys, comm = grid("case300")
    expected = read_json(GRIDS / "case300.cover.json")
    got = cbdo.cover(phys, comm)
    assert sorted(map(sorted, got["sets"])) == sorted(map(sorted, expected["sets"]))


def test_arrays_and_networkx_graphs_give_the_same_cover():
    nx = pytest.importorskip("networkx")
    phys, comm = grid("case39")
    p, c = cbdo.read_edges(phys), cbdo.read_edges(comm)
    from_files = cbdo.cover(phys, comm)
    from_arrays = cbdo.cover(p, c)
    gp, gc = nx.Graph(), nx.Graph()
    gp.add_edges_from(p.tolist())
    gc.add_edges_from(c.tolist())
    from_graphs = cbdo.cover(gp, gc)
    assert from_files["sets"] == from_arrays["sets"] == from_graphs["sets"]
    assert from_graphs["d"] == from_files["d"]


def test_a_directed_networkx_graph_is_read_directed(cli, tmp_path):
    nx = pytest.importorskip("networkx")
    phys, comm = grid("case14")
    out = tmp_path / "cover.json"
    code, _, err = cli("cover", "--physical", phys, "--comm", comm, "--directed", "--json", out)
    assert code == 0, err
    want = read_json(out)
    g = nx.DiGraph(cbdo.read_edges(phys).tolist())
    assert cbdo.cover(g, comm) == want
    assert cbdo.cover(phys, comm, directed=True) == want
    assert cbdo.cover(g, comm, directed=False) == cbdo.cover(phys, comm)


def test_read_edges_keeps_file_order():
    phys, _ = grid("case14")
    rows = [tuple(map(int, l.split(","))) for l in phys.read_text().splitlines() if l and not l.startswith("#")]
    assert cbdo.read_edges(phys).tolist() == [list(r) for r in rows]


def test_bad_input_names_what_is_wrong(cli, tmp_path):
    comm = tmp_path / "comm.csv"
    comm.write_text("0,1\n2,3\n")
    phys = tmp_path / "phys.csv"
    phys.write_text("0,1\n1,2\n2,3\n")
    code, _, err = cli("cover", "--physical", phys, "--comm", comm)
    assert code != 0
    with pytest.raises(ValueError) as e:
        cbdo.cover(phys, comm)
    assert err.strip() == f"error: {e.value}"
    assert "not connected" in str(e.value)
    with pytest.raises(ValueError, match="no such file|No such file"):
        cbdo.cover(tmp_path / "missing.csv", comm)
    bad = tmp_path / "bad.csv"
    bad.write_text("0,1\n1,x\n")
    with pytest.raises(ValueError, match=r"bad\.csv:2"):
        cbdo.read_edges(bad)
    with pytest.raises(ValueError, match="row 1: node id -1"):
        cbdo.cover(np.array([[0, 1], [-1, 2]]), np.array([[0, 1], [1, 2]]))
    with pytest.raises(TypeError, match="integers"):
        cbdo.cover(np.array([[0.0, 1.0]]), np.array([[0, 1]]))
    with pytest.raises(ValueError, match="shape"):
        cbdo.cover(np.array([0, 1, 2]), np.array([[0, 1]]))
    with pytest.raises(ValueError, match="mix:W"):
        cbdo.cover(np.array([[0, 1]]), np.array([[0, 1]]), strategy="pair-merge", objective="mix:2")
    with pytest.raises(ValueError, match="does nothing here"):
        cbdo.cover(np.array([[0, 1]]), np.array([[0, 1]]), objective="max")
    with pytest.raises(ValueError, match="strategy"):
        cbdo.cover(np.array([[0, 1]]), np.array([[0, 1]]), strategy="greedy")
    nx = pytest.importorskip("networkx")
    with pytest.raises(TypeError, match="integers"):
        cbdo.cover(nx.Graph([("a", "b")]), np.array([[0, 1]]))
