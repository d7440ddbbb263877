"""Fixed-capacity buffers and the event guard's per-body flags.

A kernel that finds a buffer full stops before the body that needs more room; the caller grows
the buffer and calls again from that body, which is then redone from its own random stream.
The bed and every counter must come out exactly as if the buffers had been large enough.
"""
from __future__ import annotations

import importlib

import numpy as np
import pytest

import sdbd
from sdbd.verify import check_packing

deposit_module = importlib.import_module("sdbd.deposit")


def _tiny_buffers(monkeypatch):
    """Make every growable buffer of a run start (nearly) empty."""
    original = deposit_module._State.__init__

    def init(self, scene, fast=None):
        original(self, scene, fast)
        blocks, off = [], 0
        for lev in range(len(self.gi)):  # every grid level 4 layers high
            nx, ny, start = int(self.gi[lev, 0]), int(self.gi[lev, 1]), int(self.gi[lev, 5])
            blocks.append(self.head[start:start + nx * ny * 4])
            self.gi[lev, 2], self.gi[lev, 5] = 4, off
            off += nx * ny * 4
        self.head = np.concatenate(blocks)
        self.contact_other = self.contact_other[:64].copy()
        if len(self.contact_sph):
            self.contact_sph = self.contact_sph[:64].copy()
        n0 = int(self.nfix[0])
        keep = n0 + 4 * self.mcap + 16
        self.fpos, self.frad, self.nxt = self.fpos[:keep].copy(), self.frad[:keep].copy(), self.nxt[:keep].copy()
        self.guard_ids = self.guard_ids[:1].copy()

    monkeypatch.setattr(deposit_module._State, "__init__", init)


def _same(a, b):
    A, B = a.to_arrays(), b.to_arrays()
    for k in A:
        if k == "meta":
            continue
        assert A[k].shape == B[k].shape and np.array_equal(A[k], B[k]), k
    assert a.meta["counters"] == b.meta["counters"]
    assert a.meta["guard_frozen_bodies"] == b.meta["guard_frozen_bodies"]


@pytest.mark.parametrize("fast", [True, False])
@pytest.mark.parametrize("shape", ["sphere", "rod:2", "sphere 1:50"])
def test_growing_buffers_change_nothing(monkeypatch, fast, shape):
    if shape == "rod:2" and fast:
        pytest.skip("the fast path is for single spheres")
    if shape == "sphere 1:50":  # two grid levels: growing the first moves the second's block
        mix = [(sdbd.parse_shape("sphere", diameter=0.1), 0.995), (sdbd.parse_shape("sphere", diameter=5.0), 0.005)]
        scene = sdbd.Scene.periodic_box(mix, count=1500, base=(6, 6), seed=3)
        assert deposit_module._State(scene).gi.shape[0] == 2
    else:
        scene = sdbd.Scene.periodic_box(sdbd.parse_shape(shape), count=600, base=(4, 4), seed=3)
    ref = sdbd.deposit(scene, fast_path=fast)
    _tiny_buffers(monkeypatch)
    grown = sdbd.deposit(scene, fast_path=fast)
    _same(ref, grown)
    # the counters are per body: the total of the contact, release and bottom events is the events
    c = grown.meta["counters"]
    assert c["events"] == c["contact_events"] + c["releases"] + c["bottom_events"]


@pytest.mark.parametrize("shape, count, base, fast", [("sphere", 3000, 5.0, True), ("spiky:2", 300, 8.0, False)])
def test_guard_frozen_bodies_are_flagged(monkeypatch, shape, count, base, fast):
    """With a guard of ten events some bodies are frozen mid-descent: each is listed, in order,
    exactly once, and they include every body the independent checker finds unstable."""
    scene = sdbd.Scene.periodic_box(sdbd.parse_shape(shape), count=count, base=(base, base), seed=2,
                                    max_events_per_body=10, on_guard="freeze")
    p = sdbd.deposit(scene, fast_path=fast)
    assert p.meta.get("kernel", "general") == ("spheres" if fast else "general")
    ids = p.meta["guard_frozen_bodies"]
    c = p.meta["counters"]
    assert len(ids) == c["frozen_by_guard"] > 5
    assert ids == sorted(set(ids)) and all(0 <= k < p.n_bodies for k in ids)
    rep = check_packing(p)
    assert rep.n_overlaps == 0
    assert rep.n_unstable > 0
    assert set(rep.unstable_ids) <= set(ids)
    assert rep.n_unstable_flagged == rep.n_unstable
    # the same flags whatever the buffers (the id buffer starts with room for one), in both kernels
    _tiny_buffers(monkeypatch)
    _same(p, sdbd.deposit(scene, fast_path=fast))
    if fast:
        assert sdbd.deposit(scene, fast_path=False).meta["guard_frozen_bodies"] == ids


def test_no_guard_no_flags():
    p = sdbd.deposit(sdbd.Scene.periodic_box(sdbd.parse_shape("sphere"), count=200, base=(5, 5), seed=1))
    assert p.meta["guard_frozen_bodies"] == [] and p.meta["counters"]["frozen_by_guard"] == 0
