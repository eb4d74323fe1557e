"""Resampling on a real Dask cluster: a LocalCluster of two worker processes, always
closed, with bounded waits. The distributed set equals the one-process set (every
array, bit for bit) on a multi-block case with an overlapping pair, whatever the number
of workers, and a worker killed mid-task changes nothing."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import curved_grid

import curvisplat as cs
from curvisplat.cli import main

distributed = pytest.importorskip("dask.distributed")
pytestmark = [
    pytest.mark.slow,
    # the cluster's own sockets and notices, not ours
    pytest.mark.filterwarnings("ignore::ResourceWarning"),
    pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning"),
    pytest.mark.filterwarnings("ignore::UserWarning:distributed"),
]
WAIT_S = 180


def shifted(grid: cs.CurvilinearGrid, dx: float) -> cs.CurvilinearGrid:
    return cs.CurvilinearGrid(grid.points + np.array([dx, 0.0, 0.0]), dict(grid.fields))


@pytest.fixture(scope="module")
def blocks():
    """Four blocks: an overlapping pair (one part: the overset rule needs both), and two
    apart (a part each)."""
    g = curved_grid((15, 12, 8))
    g = g.with_fields(density=g.points[..., 0] + 0.3 * g.points[..., 2] ** 2)
    return [g, shifted(g, 0.5), shifted(g, 6.0), shifted(g, 12.0)]


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=":0") as c:  # fmt: skip
        yield c


@pytest.fixture(scope="module")
def client(cluster):
    with distributed.Client(cluster, timeout="60s") as c:
        yield c


def _gather(dset):
    distributed.wait(dset.futures, timeout=WAIT_S)
    return dset.gather()


def assert_same(a: cs.SplatSet, b: cs.SplatSet) -> None:
    keys_a, keys_b = set(a._arrays()), set(b._arrays())
    assert keys_a == keys_b
    for key in keys_a:
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    for key in ("darts", "volume", "bounds", "scalar_range", "levels", "parameters"):
        assert a.meta.get(key) == b.meta.get(key), key


def test_the_distributed_set_is_the_one_process_set(blocks, client):
    one = cs.resample(blocks, "density")
    dset = cs.resample(blocks, "density", client=client)
    assert isinstance(dset, cs.sampling.DistributedSplatSet)
    assert dset.n_parts == 3  # the overlapping pair is one part
    assert_same(_gather(dset), one)
    assert one.poisson_violations() == 0


def test_whatever_the_number_of_workers(blocks, client):
    with distributed.LocalCluster(n_workers=1, processes=True, threads_per_worker=1,
                                  dashboard_address=":0") as c1, distributed.Client(c1) as one:  # fmt: skip
        single = _gather(cs.resample(blocks, "density", client=one, lam=0.6))
    assert_same(single, _gather(cs.resample(blocks, "density", client=client, lam=0.6)))


def test_save_writes_the_gathered_set(blocks, client, tmp_path):
    dset = cs.resample(blocks[2:], "density", client=client, weights=False)
    distributed.wait(dset.futures, timeout=WAIT_S)
    dset.save(tmp_path / "parts.npz")
    assert_same(cs.SplatSet.load(tmp_path / "parts.npz"), cs.resample(blocks[2:], "density",
                                                                      weights=False))  # fmt: skip
    with pytest.raises(cs.ParameterError, match="client"):
        cs.resample(blocks, "density", client=client, max_points=1000)


def test_target_points_on_the_cluster_finds_the_same_set(blocks, client):
    one = cs.resample(blocks, "density", target_points=3000)
    assert abs(one.n_points - 3000) <= 150
    assert_same(_gather(cs.resample(blocks, "density", client=client, target_points=3000)), one)


def test_blocks_read_on_the_workers_give_the_one_process_set(blocks, client, tmp_path):
    """Blocks given as file references: the workers read them and the client plans
    from their summaries. Blocks apart, a single block, and (read here instead, as
    their cells must be side by side) an overlapping pair: each the one-process set."""
    import pickle

    apart = tmp_path / "apart.npz"
    cs.write_npz(apart, [blocks[0], blocks[2], blocks[3]])
    refs = cs.io.block_files(apart)
    assert [r.block for r in refs] == [0, 1, 2]
    assert len(pickle.dumps(refs)) < 2000  # what goes to the workers: names, not arrays
    want = cs.resample(cs.io.read_blocks(apart), "density")
    dset = cs.resample(refs, "density", client=client)
    assert dset.n_parts == 3
    assert_same(_gather(dset), want)
    assert_same(cs.resample(refs, "density"), want)  # without a client: read here
    single = tmp_path / "one.npz"
    cs.write_npz(single, [blocks[0]])
    assert_same(_gather(cs.resample(cs.io.block_files(single), "density", client=client,
                                    lam=0.6)),
                cs.resample(cs.io.read_blocks(single), "density", lam=0.6))  # fmt: skip
    overset = tmp_path / "overset.npz"
    cs.write_npz(overset, blocks)
    assert_same(_gather(cs.resample(cs.io.block_files(overset), "density", client=client)),
                cs.resample(cs.io.read_blocks(overset), "density"))  # fmt: skip
    with pytest.raises(cs.ParameterError, match="target_points"):
        cs.resample(refs, "density", client=client, target_points=2000)
    with pytest.raises(cs.FieldError, match="pressure"):
        _gather(cs.resample(refs, "pressure", client=client))


def test_the_composited_image_is_the_one_process_image(blocks, client):
    """Four blocks (an overset pair), 8 regions on two workers, three views (one in
    perspective, one through the stack of blocks): the client's composite equals the
    one-process render of the gathered set with the same (default) options, and only
    region images came back per frame."""
    from curvisplat.splatting.distributed import DistributedRenderer

    dset = cs.resample(blocks, "density", client=client)
    whole = _gather(dset)
    tf = cs.TransferFunction.from_colormap("viridis", opacity=[(0.0, 0.0), (1.0, 0.9)])
    options = cs.RenderOptions()  # 8 regions
    one = cs.SplatRenderer(whole, tf, options)
    plain = cs.SplatRenderer(whole, tf, cs.RenderOptions(regions=1))
    views = [
        cs.Camera.orbit(whole.bounds.ravel(), 160, 120, azimuth=30, elevation=25),
        cs.Camera.orbit(whole.bounds.ravel(), 160, 120, azimuth=95, elevation=-10),
        cs.Camera.orbit(whole.bounds.ravel(), 150, 150, azimuth=200, elevation=40,
                        perspective=True),
    ]  # fmt: skip
    with DistributedRenderer(dset, tf, options) as renderer:
        assert renderer.regions.n_regions == 8
        assert sum(renderer.region_sizes) == whole.n_points
        assert min(renderer.region_sizes) > 0
        for cam in views:
            image = renderer.render(cam)
            want = one.render(cam)
            assert np.any(want[..., 3] > 0.2)
            assert np.abs(image - want).max() <= 1e-4
            # only H x W x 5 float32 region frames at most came back
            assert 0 < renderer.bytes_last_frame <= 8 * cam.width * cam.height * 5 * 4
            # one process's plain per-pixel depth order differs only near split planes
            assert np.abs(image - plain.render(cam)).mean() < 2e-4
        renderer.set_transfer_function(cs.TransferFunction.default())
        cam = views[0]
        got = renderer.render(cam)
        one.set_transfer_function(cs.TransferFunction.default())
        assert np.abs(got - one.render(cam)).max() <= 1e-4
    # the one-shot call too
    assert np.abs(cs.render(dset, cam) - one.render(cam)).max() <= 1e-4


def test_a_set_of_few_points_renders_with_empty_regions(client):
    """Five points in 8 regions: the empty regions send nothing, and the image is still
    the one-process image."""
    g = curved_grid((4, 3, 3))
    g = g.with_fields(density=g.points[..., 0])
    dset = cs.resample(g, "density", client=client, lam=0.15)
    whole = _gather(dset)
    assert whole.n_points < 8
    cam = cs.Camera.orbit(whole.bounds.ravel(), 40, 30, azimuth=20, elevation=10)
    from curvisplat.splatting.distributed import DistributedRenderer

    with DistributedRenderer(dset) as renderer:
        assert 0 in renderer.region_sizes
        assert np.abs(renderer.render(cam) - cs.render(whole, cam)).max() <= 1e-4


def test_a_worker_killed_between_frames_changes_no_frame(blocks, client):
    """A worker SIGKILLed after the first frame: Dask rebuilds its regions from their
    lineage (the parts' tasks) and the next frame is still the one-process frame."""
    import os
    import signal
    import time

    from curvisplat.splatting.distributed import DistributedRenderer

    dset = cs.resample(blocks, "density", client=client, lam=0.6)
    whole = _gather(dset)
    cam = cs.Camera.orbit(whole.bounds.ravel(), 120, 90, azimuth=50, elevation=30)
    want = cs.render(whole, cam)
    with DistributedRenderer(dset) as renderer:
        assert np.abs(renderer.render(cam) - want).max() <= 1e-4
        pids = client.run(os.getpid)
        os.kill(pids[sorted(pids)[0]], signal.SIGKILL)
        time.sleep(0.5)
        assert np.abs(renderer.render(cam) - want).max() <= 1e-4


def test_distributed_rendering_refuses_what_it_cannot_do_alike(blocks, client):
    dset = cs.resample(blocks[2:], "density", client=client, weights=False)
    with pytest.raises(cs.ParameterError, match="weights"):
        cs.render(dset)
    with pytest.raises(cs.ParameterError, match="shading"):
        cs.render(dset, options=cs.RenderOptions(shade=True, normalisation="paper"))
    with pytest.raises(cs.ParameterError, match="power of two"):
        cs.RenderOptions(regions=6)


def test_a_worker_killed_mid_task_changes_nothing(client):
    """Larger parts (each a few hundred ms), the first worker killed while they run:
    Dask runs its tasks again on the worker the nanny restarts, or the other one."""
    g = curved_grid((30, 24, 16))
    g = g.with_fields(density=g.points[..., 0] + 0.3 * g.points[..., 2] ** 2)
    parts = [g, shifted(g, 6.0), shifted(g, 12.0), shifted(g, 18.0)]
    import os
    import signal
    import time

    want = cs.resample(parts, "density")
    pids = client.run(os.getpid)  # worker address -> process id
    victim = sorted(pids)[0]
    dset = cs.resample(parts, "density", client=client)
    time.sleep(0.3)
    os.kill(pids[victim], signal.SIGKILL)
    assert_same(_gather(dset), want)
    assert victim not in client.scheduler_info()["workers"]  # it did die (the nanny restarts it)


def test_the_command_line_resamples_on_local_workers(tmp_path, capsys):
    path = tmp_path / "fin.npz"
    assert main(["resample", "--workers", "2", "-o", str(path), "--quiet"]) == 0
    assert_same(cs.SplatSet.load(path), cs.resample(cs.datasets.blunt_fin(), "density"))
    assert main(["resample", "--workers", "0", "-o", str(path), "--quiet"]) == 2
    assert main(["resample", "--scheduler", "tcp://127.0.0.1:1", "-o", str(path), "--quiet"]) == 2
    assert "scheduler" in capsys.readouterr().err
