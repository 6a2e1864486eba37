#!/usr/bin/env python3
"""A plain-Python reference of MODEL.md sections 1-3: the paper's cover
algorithm (phase 1, phase 2 with the merge limit), the validity check, the
Pareto moves of section 2, S_pc and the statistics, written as a Python
programmer would write them (lists, sets, dicts; no numpy), for timing
`cbdo cover` side by side with it.

    python3 cover_reference.py PHYSICAL.csv COMM.csv [--out cover.json]
        [--merge-limit 4096] [--n 2]

prints one JSON line of timings (seconds: read, phase 1, phase 2, checks,
whole) to stdout; `--out` writes the cover in the layout of the shipped
`data/grids/NAME.cover.json` (the keys it shares with them: `sets`, `d`,
`valid`, `pareto_moves`, `similarity`, `merge_limit_hit`, `phase1_sets`,
`merge_log`). Undirected physical networks only (the shipped grids).
`cargo run --release -p bench-suite --bin scaling -- cover-python` checks
it against the shipped covers and times both.
"""

import json
import sys
import time
from collections import deque


def read_edges(path):
    edges = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            u, v = line.split(",")[:2]
            edges.append((int(u), int(v)))
    return edges


def adjacency(nodes, edges):
    adj = [set() for _ in range(nodes)]
    for u, v in edges:
        if u != v:
            adj[u].add(v)
            adj[v].add(u)
    return [sorted(a) for a in adj]


def bfs_paths(comm, i, targets):
    """MODEL.md section 3: the union of the BFS tree paths Pa(i, j), j in
    targets (neighbours visited in increasing index, first discoverer is the
    parent)."""
    parent = {i: i}
    want = set(targets)
    want.discard(i)
    queue = deque([i])
    while queue and want:
        u = queue.popleft()
        for w in comm[u]:
            if w not in parent:
                parent[w] = u
                want.discard(w)
                queue.append(w)
    out = {i}
    for j in targets:
        while j not in out:
            out.add(j)
            j = parent[j]
    return out


def phase1(phys, comm, nodes):
    order = sorted(range(nodes), key=lambda i: (len(comm[i]), -len(phys[i]), i))
    sets = []
    member = [[] for _ in range(nodes)]
    for i in order:
        covered = set()
        for p in member[i]:
            covered |= sets[p]
        missing = [j for j in phys[i] if j not in covered]
        if missing:
            o = bfs_paths(comm, i, missing)
            for k in o:
                member[k].append(len(sets))
            sets.append(o)
    for i in range(nodes):
        if not member[i]:
            member[i].append(len(sets))
            sets.append({i})
    return sets, member


def subsets(sets, ids, limit):
    """M_i: subsets of ids (ascending) of >= 2 sets meeting in >= 2 nodes,
    in pre-order, the first `limit` of them, and whether more exist."""
    out = []
    hit = False

    def extend(prefix, inter, start):
        nonlocal hit
        for b in range(start, len(ids)):
            both = inter & sets[ids[b]]
            if len(both) >= 2:
                if len(out) == limit:
                    hit = True
                    return
                out.append(prefix + [ids[b]])
                extend(prefix + [ids[b]], both, b + 1)
                if hit:
                    return

    for a in range(len(ids)):
        extend([ids[a]], sets[ids[a]], a + 1)
        if hit:
            break
    out.sort(key=lambda j: (len(j), j))
    return out, hit


def phase2(phys, comm, nodes, sets, member, limit):
    order = sorted(range(nodes), key=lambda i: (-len(comm[i]), -len(phys[i]), i))
    member = [set(m) for m in member]
    d = [sum(len(sets[p]) for p in member[i]) for i in range(nodes)]
    log, hits = [], []
    for i in order:
        ids = sorted(p for p in member[i] if sets[p])
        m_i, hit = subsets(sets, ids, limit)
        if hit:
            hits.append(i)
        for j in m_i:
            alive = [p for p in j if sets[p]]
            if len(alive) < 2:
                continue
            u = set()
            for p in alive:
                u |= sets[p]
            ds = len(u)
            c1 = all(ds - d[l] <= d[i] - ds for l in u if l != i)
            c2 = ds * ds <= sum(d[l] for l in u)
            if not (c1 and c2):
                continue
            into = min(alive)
            for p in alive:
                for k in sets[p]:
                    member[k].discard(p)
                    d[k] -= len(sets[p])
                if p != into:
                    sets[p] = set()
            sets[into] = u
            for k in u:
                member[k].add(into)
                d[k] += ds
            log.append({"node": i, "J": j, "into": into, "size": ds})
    return [s for s in sets if s], log, sorted(hits)


def connected(comm, s, without=None):
    nodes = set(s)
    nodes.discard(without)
    if not nodes:
        return True
    start = next(iter(nodes))
    seen = {start}
    queue = deque([start])
    while queue:
        u = queue.popleft()
        for w in comm[u]:
            if w in nodes and w not in seen:
                seen.add(w)
                queue.append(w)
    return len(seen) == len(nodes)


def memberships(nodes, sets):
    member = [[] for _ in range(nodes)]
    for p, s in enumerate(sets):
        for k in s:
            member[k].append(p)
    return member


def validity(phys, comm, nodes, sets, member):
    errors = []
    for i in range(nodes):
        if not member[i]:
            errors.append(f"node {i} is in no cover set")
    for p, s in enumerate(sets):
        if not connected(comm, s):
            errors.append(f"set {p} is not connected")
    for i in range(nodes):
        union = set()
        for p in member[i]:
            union |= sets[p]
        for j in phys[i]:
            if j not in union:
                errors.append(f"node {i} misses neighbour {j}")
    return errors


def shared(member, a, b):
    return len(set(member[a]) & set(member[b]))


def pareto_moves(phys, comm, sets, member):
    """Every node deletion (sets in id order, nodes ascending), then every
    set deletion (the lowest-id superset), as the shipped covers list them."""
    moves, deletions = [], []
    for p, s in enumerate(sets):
        if len(s) >= 2:
            for v in sorted(s):
                if len(member[v]) < 2:
                    continue
                if any(j in s and shared(member, v, j) < 2 for j in phys[v]):
                    continue
                if any(k != v and v in phys[k] and shared(member, k, v) < 2 for k in s):
                    continue
                if connected(comm, s, without=v):
                    moves.append({"move": "delete_node", "set": p, "node": v})
        first = min(s)
        for q in member[first]:
            if q != p and s <= sets[q]:
                deletions.append({"move": "delete_set", "set": p, "superset": q})
                break
    return moves + deletions


def similarity(pe, ce):
    a = {(min(u, v), max(u, v)) for u, v in pe if u != v}
    b = {(min(u, v), max(u, v)) for u, v in ce if u != v}
    if not a and not b:
        return 1.0
    return 2 * len(a & b) / (len(a) + len(b))


def main():
    args = sys.argv[1:]
    out, limit, n = None, 4096, 2
    if "--out" in args:
        k = args.index("--out")
        out = args[k + 1]
        del args[k : k + 2]
    if "--merge-limit" in args:
        k = args.index("--merge-limit")
        limit = int(args[k + 1])
        del args[k : k + 2]
    if "--n" in args:
        k = args.index("--n")
        n = int(args[k + 1])
        del args[k : k + 2]
    t0 = time.perf_counter()
    pe, ce = read_edges(args[0]), read_edges(args[1])
    nodes = 1 + max(max(max(e) for e in pe), max(max(e) for e in ce))
    phys, comm = adjacency(nodes, pe), adjacency(nodes, ce)
    t1 = time.perf_counter()
    sets, member = phase1(phys, comm, nodes)
    phase1_sets = [sorted(s) for s in sets]
    t2 = time.perf_counter()
    final, log, hits = phase2(phys, comm, nodes, sets, member, limit)
    t3 = time.perf_counter()
    member = memberships(nodes, final)
    d = [sum(len(final[p]) for p in member[i]) for i in range(nodes)]
    errors = validity(phys, comm, nodes, final, member)
    moves = pareto_moves(phys, comm, final, member)
    spc = similarity(pe, ce)
    lower = [len(phys[i]) + 1 for i in range(nodes)]
    stats = {
        "n": n,
        "max_dim": n * max(d),
        "min_dim": n * min(d),
        "mean_dim": n * sum(d) / nodes,
        "sum_d": sum(d),
        "sets_count": len(final),
        "lower_bound_sum": sum(lower),
    }
    t4 = time.perf_counter()
    if out:
        with open(out, "w") as f:
            json.dump(
                {
                    "nodes": nodes,
                    "sets": [sorted(s) for s in final],
                    "d": d,
                    "valid": not errors,
                    "validity_errors": errors,
                    "pareto_moves": moves,
                    "similarity": spc,
                    "stats": stats,
                    "merge_limit_hit": hits,
                    "phase1_sets": phase1_sets,
                    "merge_log": log,
                },
                f,
            )
    t5 = time.perf_counter()
    print(
        json.dumps(
            {
                "read_s": t1 - t0,
                "phase1_s": t2 - t1,
                "phase2_s": t3 - t2,
                "solve_s": t3 - t1,
                "checks_s": t4 - t3,
                "whole_s": t5 - t0,
            }
        )
    )


if __name__ == "__main__":
    main()
