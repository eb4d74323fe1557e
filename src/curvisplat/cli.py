"""The ``curvisplat`` command-line tool.

``main(argv)`` takes a token list, so tests call it directly. Each command is a thin
layer over the library; every :class:`CurvisplatError` becomes one line on stderr and
exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence

from . import prebuilt
from .camera import DEFAULT_AZIMUTH, DEFAULT_ELEVATION, DEFAULT_SIZE, Camera
from .errors import CurvisplatError
from .grid import CurvilinearGrid, union_bounds


def _add_input(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "file",
        nargs="?",
        help="grid file (PLOT3D, .vts, .vtk, .npz); default: the bundled NASA blunt fin",
    )
    p.add_argument("--q", help="PLOT3D solution (Q) file for a PLOT3D grid")
    p.add_argument("--f", help="PLOT3D function (F) file for a PLOT3D grid")


def load_blocks(args: argparse.Namespace) -> list[CurvilinearGrid]:
    """The grids named by the input arguments (the blunt fin when none is given)."""
    from .datasets import blunt_fin_paths
    from .io import read_blocks

    if args.file is None:
        xyz, q = blunt_fin_paths()
        return read_blocks(xyz, q if args.q is None else args.q)
    options = {"f": args.f} if getattr(args, "f", None) else {}
    return read_blocks(args.file, args.q, **options)


def _add_field(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scalar", help="field to render (default: density)")
    p.add_argument(
        "--blocks",
        help="blocks of a multi-block file to use, as 0,2,... (default: all, as one grid)",
    )
    p.add_argument("--block", type=int, help="one block of a multi-block file (as --blocks N)")


def _add_splat_input(p: argparse.ArgumentParser) -> None:
    """A grid (resampled through the cache) or a saved splat set, and how to sample."""
    p.add_argument("file", nargs="?", help="grid file or splat set (.npz); default: the blunt fin")
    p.add_argument("--q", help="PLOT3D solution (Q) file for a PLOT3D grid")
    _add_sampling(p)


def _add_sampling(p: argparse.ArgumentParser) -> None:
    _add_field(p)
    p.add_argument("--lam", type=float, help="sampling density lambda (default 0.79)")
    p.add_argument("--nu", type=float, help="variance threshold nu (default 4)")
    p.add_argument("--ratio", type=float, help="sphere/ellipsoid ratio threshold C (default 10)")
    p.add_argument("--target-points", type=int, help="find lambda for this many points")
    p.add_argument("--seed", type=int, help="random seed (default 0)")
    p.add_argument(
        "--weights",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="per-point kernel weights (default: on; --no-weights resamples faster and "
        "renders less exactly)",
    )


def _add_dask(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("Dask (extra: dask)")
    g.add_argument("--scheduler", help="resample on this running Dask scheduler (tcp://host:8786)")
    g.add_argument("--workers", type=int, help="resample on a local cluster of N processes")


def sampling_params(args: argparse.Namespace) -> dict:
    """Keywords of :func:`curvisplat.resample` given on the command line."""
    names = {
        "lam": "lam",
        "nu": "nu",
        "ratio": "ratio_threshold",
        "target_points": "target_points",
        "seed": "seed",
    }
    out = {kw: getattr(args, a) for a, kw in names.items() if getattr(args, a, None) is not None}
    if getattr(args, "weights", None) is not None:
        out["weights"] = args.weights
    return out


def input_files(args: argparse.Namespace) -> list:
    """The files a grid is read from, for the cache key."""
    from .datasets import blunt_fin_paths

    if args.file is None:
        xyz, q = blunt_fin_paths()
        return [xyz, args.q or q, None]
    return [args.file, args.q, getattr(args, "f", None)]


def block_numbers(args: argparse.Namespace, count: int) -> list[int]:
    """The blocks ``--block`` or ``--blocks`` name (all when neither does)."""
    if args.block is not None and args.blocks is not None:
        raise CurvisplatError("give --block or --blocks, not both")
    if args.block is not None:
        chosen = [args.block]
    elif args.blocks is not None:
        try:
            chosen = [int(v) for v in args.blocks.split(",")]
        except ValueError:
            raise CurvisplatError(
                f"--blocks must be numbers as 0,2,..., got {args.blocks!r}"
            ) from None
    else:
        return list(range(count))
    for b in chosen:
        if not 0 <= b < count:
            raise CurvisplatError(f"block {b}: the file has {count} block(s), 0 .. {count - 1}")
    if len(set(chosen)) != len(chosen):
        raise CurvisplatError(f"--blocks names a block twice: {args.blocks}")
    return chosen


def pick_blocks(args: argparse.Namespace) -> tuple[list[CurvilinearGrid], list[int]]:
    """The blocks of the input that ``--block`` / ``--blocks`` name, and their numbers."""
    blocks = load_blocks(args)
    chosen = block_numbers(args, len(blocks))
    return [blocks[b] for b in chosen], chosen


def load_splats(args: argparse.Namespace, progress: bool = True, warm_renderer: bool = False):
    """A SplatSet from a splat file, or the input grid resampled (through the cache).

    ``warm_renderer``: when a grid must be resampled, compile the renderer's kernels
    meanwhile (:class:`curvisplat.splatting.warmup.Alongside`). Returns (splats, origin)
    with origin "splat file", "cached splats" or "resampled".
    """
    import contextlib

    from .cache import cached_resample
    from .io import detect_format
    from .splatset import SplatSet
    from .splatting.warmup import Alongside

    if args.file is not None and detect_format(args.file) == "splats":
        splats = SplatSet.load(args.file)
        held = splats.meta.get("scalar")
        if getattr(args, "scalar_given", False) and held and args.scalar != held:
            raise CurvisplatError(
                f"{args.file}: the splats carry {held!r}, not {args.scalar!r}; give the grid"
                f" file, or resample it with --scalar {args.scalar}"
            )
        return splats, "splat file"
    grids, chosen = pick_blocks(args)  # read once here: bad input fails before any sampling
    scalar = grids[0].field_name(args.scalar)
    for g in grids:  # an unknown field fails now, with the list of known ones
        g.scalar(scalar)
    with Alongside(warm_renderer) as helper, contextlib.ExitStack() as stack:
        splats, hit = cached_resample(
            lambda: grids,
            input_files(args),
            chosen,
            scalar,
            sampling_params(args),
            progress,
            helper.start,
            more_options=lambda: _client_options(args, stack),
        )
    return splats, "cached splats" if hit else "resampled"


def _client_options(args: argparse.Namespace, stack) -> dict:
    """``{"client": ...}`` when ``--scheduler`` or ``--workers`` asks for Dask (the
    cluster opened now, on a cache miss, and closed with ``stack``), else nothing."""
    client = stack.enter_context(dask_client(args))
    return {} if client is None else {"client": client}


def cmd_info(args: argparse.Namespace) -> int:
    from .analysis import grid_summary

    blocks = load_blocks(args)
    summary = {"blocks": [grid_summary(g) for g in blocks]}
    if args.json:
        print(json.dumps(summary))
        return 0
    source = blocks[0].meta.get("source", "")
    print(f"{source}: {len(blocks)} block(s)")
    for b, s in enumerate(summary["blocks"]):
        i, j, k = s["dims"]
        x0, x1, y0, y1, z0, z1 = s["bounds"]
        name = f" ({s['name']})" if s["name"] else ""
        print(f"block {b}{name}: {i} x {j} x {k} = {s['points']} points, {s['cells']} cells")
        print(f"  bounds  x {x0:.6g} .. {x1:.6g}  y {y0:.6g} .. {y1:.6g}  z {z0:.6g} .. {z1:.6g}")
        iblank = "no"
        if s["iblank"]:
            iblank = (
                f"yes ({s['blanked_points']} blanked points, {s['blanked_cells']} cells hidden)"
            )
        print(f"  iblank  {iblank}")
        if s["cell_averaged"]:
            print(
                f"  cell-centred in the file, averaged to the nodes: {', '.join(s['cell_averaged'])}"
            )
        width = max((len(n) for n in s["fields"]), default=0)
        for name, (lo, hi) in s["fields"].items():
            rng = "no finite value" if lo is None else f"{lo:.6g} .. {hi:.6g}"
            print(f"  {name:<{width}}  {rng}")
        if s["vectors"]:
            print(f"  vectors {', '.join(s['vectors'])}")
        qd = s["quality"]
        ratio = "inf" if qd["edge_ratio"] is None else f"{qd['edge_ratio']:.4g}"
        print(
            f"  cells   edge {qd['min_edge']:.4g} .. {qd['max_edge']:.4g} (ratio {ratio}), "
            f"{qd['degenerate_cells']} degenerate, {qd['inverted_cells']} inverted, "
            f"{qd['orientation']}"
        )
    return 0


def dask_client(args: argparse.Namespace):
    """A context manager giving the Dask client ``--scheduler`` or ``--workers`` names
    (a LocalCluster of processes, closed on exit), or None."""
    import contextlib

    address, workers = getattr(args, "scheduler", None), getattr(args, "workers", None)
    if address is None and workers is None:
        return contextlib.nullcontext(None)
    if address is not None and workers is not None:
        raise CurvisplatError("give --scheduler or --workers, not both")
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise CurvisplatError("Dask needs pip install 'curvisplat[dask]'") from None
    if workers is not None and workers < 1:
        raise CurvisplatError(f"--workers must be at least 1, got {workers}")

    @contextlib.contextmanager
    def connect():
        if address is not None:
            try:
                client = Client(address, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise CurvisplatError(f"cannot reach the scheduler {address}: {exc}") from None
            with client:
                yield client
            return
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=":0", env={"NUMBA_NUM_THREADS": "1"}) as cluster, Client(cluster) as client:  # fmt: skip
            yield client

    return connect()


def cmd_resample(args: argparse.Namespace) -> int:
    import time

    from .sampling import resample

    grids, _ = pick_blocks(args)
    t0 = time.perf_counter()
    with dask_client(args) as client:
        if client is None:
            splats = resample(grids, grids[0].field_name(args.scalar), progress=not args.quiet,
                              **sampling_params(args))  # fmt: skip
        else:
            splats = resample(grids, grids[0].field_name(args.scalar), client=client,
                              **sampling_params(args)).gather()  # fmt: skip
    seconds = time.perf_counter() - t0
    coverage = splats.coverage(grids, n=100_000)
    splats.save(args.output)
    blocks = f" from {len(grids)} blocks" if len(grids) > 1 else ""
    print(
        f"{args.output}: {splats.n_spheres} spheres, {splats.n_ellipsoids} ellipsoids{blocks}, "
        f"{seconds:.2f} s, coverage {100 * coverage:.2f} %"
    )
    return 0


def cmd_samples(args: argparse.Namespace) -> int:
    from .plates import save_samples_png

    splats, _ = load_splats(args)
    save_samples_png(
        splats, args.output, size=args.size, azimuth=args.azimuth, elevation=args.elevation
    )
    print(f"{args.output}: {splats.n_spheres} sphere and {splats.n_ellipsoids} ellipsoid centres")
    return 0


def _add_view(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("view")
    g.add_argument("--size", type=int, help=f"square image size in pixels (default {DEFAULT_SIZE})")
    g.add_argument("--width", type=int, help="image width in pixels")
    g.add_argument("--height", type=int, help="image height in pixels")
    g.add_argument(
        "--azimuth",
        type=float,
        default=DEFAULT_AZIMUTH,
        help=f"degrees (default {DEFAULT_AZIMUTH:g})",
    )
    g.add_argument(
        "--elevation",
        type=float,
        default=DEFAULT_ELEVATION,
        help=f"degrees (default {DEFAULT_ELEVATION:g})",
    )
    g.add_argument("--roll", type=float, default=0.0, help="degrees (default 0)")
    g.add_argument("--zoom", type=float, default=1.0, help="magnification (default 1)")
    g.add_argument("--perspective", action="store_true", help="perspective projection")
    g.add_argument("--view-angle", type=float, default=30.0, help="perspective view angle, degrees")
    g.add_argument("--camera", help="camera file (JSON); sets the view and the image size")
    g.add_argument("--save-camera", help="write the camera used to this file")
    t = p.add_argument_group("transfer function")
    t.add_argument("--tf", help="ParaView-style transfer function file (JSON)")
    t.add_argument("--cmap", help="matplotlib colormap name (default: blue to red)")
    t.add_argument(
        "--opacity",
        help="opacity control points as x:a,x:a,... with x a fraction of the range (default 0:0,1:0.5)",
    )
    t.add_argument("--unit-distance", type=float, help="opacity unit distance, world units")
    o = p.add_argument_group("output")
    o.add_argument("--background", default="black", help="black, white or R,G,B (default black)")
    o.add_argument("--kernel", choices=["gaussian", "tent", "tent-table"], default="gaussian")
    o.add_argument(
        "--postfilter",
        type=float,
        default=0.0,
        help="image filter over the grid's pixels, standard deviation in pixels (default 0, off)",
    )
    o.add_argument(
        "--no-ray-normalise",
        action="store_true",
        help="do not scale each ray's optical depths so that its kernels sum to one",
    )
    o.add_argument(
        "--regions",
        type=int,
        default=8,
        help="k-d tree regions the frame is composited in, a power of two (default 8, as "
        "on a Dask cluster; 1: one depth order)",
    )
    o.add_argument(
        "--paper",
        action="store_true",
        help="the paper's method (tent table, axis lists, no normalisation)",
    )
    o.add_argument(
        "--shade",
        action="store_true",
        help="Blinn-Phong shading with a headlight, the scalar's gradient as the normal",
    )
    o.add_argument(
        "--shading",
        help="the shading's AMBIENT,DIFFUSE,SPECULAR,SHININESS (default 0.3,0.7,0.2,20)",
    )


def _size(args: argparse.Namespace) -> tuple[int, int]:
    from .errors import CameraError

    if args.size is not None and (args.width is not None or args.height is not None):
        raise CameraError("give --size or --width/--height, not both")
    for name in ("size", "width", "height"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise CameraError(f"--{name} must be at least 1 pixel, got {value}")
    if args.width is not None or args.height is not None:
        if args.width is None or args.height is None:
            raise CameraError("--width and --height go together")
        return args.width, args.height
    size = args.size if args.size is not None else DEFAULT_SIZE
    return size, size


def make_camera(args: argparse.Namespace, bounds, azimuth: float | None = None):
    """The camera named by the view arguments (a camera file wins)."""
    if args.camera:
        return Camera.load(args.camera)
    width, height = _size(args)
    return Camera.orbit(
        bounds,
        width,
        height,
        azimuth=args.azimuth if azimuth is None else azimuth,
        elevation=args.elevation,
        roll=args.roll,
        zoom=args.zoom,
        perspective=args.perspective,
        view_angle=args.view_angle,
    )


def make_tf(args: argparse.Namespace):
    """The transfer function named by the arguments."""
    from dataclasses import replace

    from .transfer import DEFAULT_COLORMAP, TransferFunction, parse_opacity

    if args.tf:
        tf = TransferFunction.load(args.tf)
    else:
        opacity = parse_opacity(args.opacity) if args.opacity else None
        tf = TransferFunction.from_colormap(args.cmap or DEFAULT_COLORMAP, opacity)
    if args.unit_distance is not None:
        tf = replace(tf, opacity_unit_distance=args.unit_distance)
    return tf


def shading_model(args: argparse.Namespace):
    """The shading model the arguments name (the defaults without ``--shading``)."""
    from .shading import Shading

    text = getattr(args, "shading", None)
    return Shading.parse(text) if text else Shading()


def render_options(args: argparse.Namespace):
    from dataclasses import replace

    from .splatting import RenderOptions

    shade = bool(getattr(args, "shade", False))
    if args.paper:
        return replace(RenderOptions.paper(), shade=shade, shading=shading_model(args))
    return RenderOptions(
        kernel=args.kernel,
        postfilter=args.postfilter,
        ray_normalise=not args.no_ray_normalise,
        shade=shade,
        shading=shading_model(args),
        regions=args.regions,
    )


def gradients_for(args: argparse.Namespace, splats, blocks=None):
    """The set with its gradients for shading: from the grid (``blocks``, else the
    input's), or as a splat file saved them."""
    from .sampling import with_gradients

    if splats.gradients() is not None:
        return splats
    if blocks is None:
        if args.file is not None and not _is_grid_file(args.file):
            raise CurvisplatError(
                f"{args.file}: this splat set holds no gradients for --shade; give the grid file"
            )
        blocks, _ = pick_blocks(args)
    return with_gradients(splats, blocks, splats.meta.get("scalar"))


def cmd_render(args: argparse.Namespace) -> int:
    import time

    from .image import parse_background, save_png, save_raw
    from .splatting import SplatRenderer

    t0 = time.perf_counter()
    # every argument is checked before the (possibly long) resampling
    background = parse_background(args.background)
    tf = make_tf(args)
    camera = make_camera(args, (0.0, 1.0, 0.0, 1.0, 0.0, 1.0)) if args.camera else None
    _size(args)
    options = render_options(args)
    splats, origin = load_splats(args, progress=not args.quiet, warm_renderer=True)
    if options.shade:
        splats = gradients_for(args, splats)
    camera = camera or make_camera(args, splats.bounds)
    renderer = SplatRenderer(splats, tf, options)
    rgba = renderer.render(camera)
    if args.raw:
        save_raw(rgba, args.raw)
    if args.colorbar:
        from .legend import save_png_with_colorbar

        save_png_with_colorbar(
            rgba, args.output, renderer.tf, background, splats.meta.get("scalar", "")
        )
    else:
        save_png(rgba, args.output, background)
    if args.save_camera:
        camera.save(args.save_camera)
    seconds = time.perf_counter() - t0
    print(
        f"{args.output}: {camera.width} x {camera.height}, {splats.n_points} splats ({origin}), "
        f"first frame {1e3 * renderer.timings.total:.0f} ms (kernels loading), {seconds:.2f} s in all"
    )
    return 0


def cmd_raycast(args: argparse.Namespace) -> int:
    import time

    from .image import parse_background, save_png, save_raw
    from .raycast import raycast

    t0 = time.perf_counter()
    background = parse_background(args.background)
    tf = make_tf(args)
    _size(args)
    grids, _ = pick_blocks(args)
    camera = make_camera(args, union_bounds(grids))
    rgba = raycast(
        grids,
        grids[0].field_name(args.scalar),
        camera,
        tf,
        step=args.step,
        shade=args.shade,
        shading=shading_model(args),
    )
    if args.raw:
        save_raw(rgba, args.raw)
    save_png(rgba, args.output, background)
    if args.save_camera:
        camera.save(args.save_camera)
    print(
        f"{args.output}: {camera.width} x {camera.height} ray cast in {time.perf_counter() - t0:.2f} s"
    )
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from .compare import compare_images, load_rgba, over, save_diff

    a, b = load_rgba(args.a), load_rgba(args.b)
    result = compare_images(a, b, args.background)
    if args.diff:
        grey = 1.0 if args.background == "white" else 0.0
        save_diff(over(a, grey), over(b, grey), args.diff)
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"{args.background if args.background != 'both' else 'worse of black and white'}: "
            f"RMSE {result['rmse']:.6g}  PSNR {result['psnr']:.2f} dB  SSIM {result['ssim']:.5f}"
            f"  (black {result['psnr_black']:.2f} dB, white {result['psnr_white']:.2f} dB,"
            f" alpha {result['psnr_alpha']:.2f} dB)"
        )
    return 0


def _series_inputs(args: argparse.Namespace) -> tuple[str | None, list[str]]:
    """(grid file, step files) of ``animate``'s inputs: FILE... and --q STEP...; the
    grid file None for the bundled blunt fin."""
    from .io.series import expand

    files = expand(args.files or [])
    steps = expand(args.q or [])
    if args.f and steps:
        raise CurvisplatError("give --q or --f solution files, not both")
    steps = steps or expand(args.f or [])
    if not files:
        return None, steps
    return files[0], files[1:] + steps


def _is_series(grid_file: str | None, steps: list[str]) -> bool:
    return (
        len(steps) > 1
        or (grid_file is not None and grid_file.lower().endswith(".pvd"))
        or (grid_file is not None and len(steps) == 1 and not _is_plot3d(grid_file))
    )


def _is_plot3d(path: str) -> bool:
    from .io import detect_format

    return detect_format(path) == "plot3d"


def parse_range(text: str) -> str | tuple[float, float]:
    """``--range``: "series", "step" or "LO,HI"."""
    if text in ("series", "step"):
        return text
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise CurvisplatError(f"--range must be series, step or LO,HI, got {text!r}") from None
    import math

    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise CurvisplatError(f"--range needs finite LO < HI, got {text!r}")
    return lo, hi


def load_series(args: argparse.Namespace, grid_file: str | None, steps: list[str]):
    """(splats, steps restricted to the chosen blocks, scalar name): a series resampled
    once (through the cache, keyed on every file), adapting to the maximum variance over
    the steps or to step ``--adapt-step``."""
    import contextlib

    from .analysis import scalar_variance
    from .cache import cached_resample
    from .datasets import blunt_fin_paths
    from .io.series import read_series, series_variance

    if grid_file is None:
        grid_file = str(blunt_fin_paths()[0])
    grids, series = read_series(grid_file, steps, function_files=bool(args.f))
    chosen = block_numbers(args, len(grids))
    scalar = grids[0].field_name(args.scalar)
    for g in grids:
        g.scalar(scalar)  # an unknown field fails now
    n = len(series)
    k = args.adapt_step
    if k is not None and not 0 <= k < n:
        raise CurvisplatError(f"--adapt-step {k}: the series has {n} steps, 0 .. {n - 1}")
    steps_used = _Chosen(series, chosen)
    for i in range(n):  # every step read once now: a bad one fails before any sampling
        steps_used[i]

    stack = contextlib.ExitStack()

    def variance() -> dict:
        if k is not None:
            more = {"variance": [scalar_variance(g.scalar(scalar)) for g in steps_used[k]]}
        else:
            more = {"variance": series_variance(series, scalar, chosen)}
        return {**more, **_client_options(args, stack)}

    files = [grid_file, *series.files] if series.grid_file else list(series.files)
    with stack:
        splats, _ = cached_resample(
            lambda: steps_used[k or 0],
            files,
            chosen,
            scalar,
            sampling_params(args),
            not args.quiet,
            extra_key={"series": "max" if k is None else k},
            more_options=variance,
        )
    return splats, steps_used, scalar


def one_solution(args: argparse.Namespace, grid_file: str | None, steps: list[str]) -> None:
    """Set ``args.file``, ``args.q`` and ``args.f`` for inputs that are no series (one
    grid and at most one solution), as the single-solution commands read them."""
    if args.adapt_step is not None:
        raise CurvisplatError("--adapt-step needs a series (several --q files, or a .pvd)")
    args.file = grid_file
    solution = steps[0] if steps else None
    args.q, args.f = (None, solution) if args.f else (solution, None)


class _Chosen:
    """A series' steps with only the chosen blocks."""

    def __init__(self, series, chosen: list[int]) -> None:
        self.series, self.chosen = series, chosen

    def __len__(self) -> int:
        return len(self.series)

    def __getitem__(self, i: int):
        step = self.series[i]
        return [step[b] for b in self.chosen]


def cmd_animate(args: argparse.Namespace) -> int:
    from .animate import FrameSink, check_animation_path, write_series, write_turntable
    from .image import parse_background

    parse_background(args.background)
    tf = make_tf(args)
    _size(args)
    options = render_options(args)
    check_animation_path(args.output)
    value_range = parse_range(args.range)
    sink = FrameSink(args.background, args.frames_dir, args.raw_dir)
    grid_file, steps = _series_inputs(args)
    if _is_series(grid_file, steps):
        splats, series, scalar = load_series(args, grid_file, steps)
        if options.shade:
            from .sampling import with_gradients

            splats = with_gradients(splats, series[args.adapt_step or 0], scalar)
        camera = make_camera(args, splats.bounds) if args.camera else None
        turn = args.turn or 0.0
        write_series(
            splats,
            series,
            scalar,
            tf,
            options,
            args.output,
            camera_for=lambda k: (
                camera or make_camera(args, splats.bounds, azimuth=args.azimuth + turn * k)
            ),
            value_range=value_range,
            sink=sink,
            fps=args.fps,
            progress=not args.quiet,
        )
        print(f"{args.output}: {len(series)} steps")
        return 0
    one_solution(args, grid_file, steps)
    splats, _ = load_splats(args, progress=not args.quiet, warm_renderer=True)
    if options.shade:
        splats = gradients_for(args, splats)
    write_turntable(
        splats,
        tf,
        options,
        args.output,
        frames=args.frames,
        camera_for=lambda az: make_camera(args, splats.bounds, azimuth=args.azimuth + az),
        background=args.background,
        fps=args.fps,
        progress=not args.quiet,
        sink=sink,
    )
    print(f"{args.output}: {args.frames} frames")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    import ipaddress

    from .errors import ParameterError
    from .image import parse_background
    from .viewer import ViewerSession, require_trame

    require_trame()  # before any resampling
    if not 0 <= args.port <= 65535:
        raise ParameterError(f"--port must be in 0 .. 65535, got {args.port}")
    if args.background not in ("black", "white"):
        parse_background(args.background)  # a bad colour gets the usual message
        raise ParameterError("the viewer's background is black or white")
    tf = make_tf(args)
    options = render_options(args)
    grid_file, steps = _series_inputs(args)
    series = None
    if _is_series(grid_file, steps):
        splats, series, _ = load_series(args, grid_file, steps)
        grids = None
    else:
        one_solution(args, grid_file, steps)
        splats, _ = load_splats(args, progress=not args.quiet, warm_renderer=True)
        grids = None
        if args.file is None or _is_grid_file(args.file):
            grids, _ = pick_blocks(args)
    if not args.frame_budget > 0:
        raise ParameterError(f"--frame-budget must be > 0 ms, got {args.frame_budget}")
    from pathlib import Path

    session = ViewerSession(
        splats, grids, tf, args.background, options, args.frame_budget, series=series,
        tf_name=Path(args.tf).stem if args.tf else None,
    )  # fmt: skip
    try:
        loopback = ipaddress.ip_address(args.host).is_loopback
    except ValueError:
        loopback = args.host == "localhost"
    if not loopback:
        print(
            f"curvisplat view: warning: listening on {args.host}, not loopback: anyone who"
            " can reach this machine can see the data",
            file=sys.stderr,
        )
    from .viewer.app import serve

    serve(session, args.host, args.port, open_browser=not args.no_browser)
    return 0


def _is_grid_file(path: str) -> bool:
    from .io import detect_format

    return detect_format(path) != "splats"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every command."""
    parser = argparse.ArgumentParser(
        prog="curvisplat",
        description="Direct volume rendering of curvilinear grids by sphere/ellipsoid splatting.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("info", help="summarise a grid file: dims, bounds, fields, cell quality")
    _add_input(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("resample", help="resample a grid with Poisson sphere/ellipsoid points")
    _add_input(p)
    _add_sampling(p)
    p.add_argument("-o", "--output", required=True, help="splat set to write (.npz)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_dask(p)
    p.set_defaults(func=cmd_resample)

    p = sub.add_parser("samples", help="draw sphere and ellipsoid centres (paper Plates 1a, 1b)")
    _add_splat_input(p)
    p.add_argument("-o", "--output", required=True, help="PNG to write")
    p.add_argument("--size", type=int, default=512, help="panel size in pixels (default 512)")
    p.add_argument("--azimuth", type=float, default=-60.0, help="view azimuth, degrees")
    p.add_argument("--elevation", type=float, default=25.0, help="view elevation, degrees")
    p.set_defaults(func=cmd_samples)

    p = sub.add_parser("render", help="render a grid or a splat set to a PNG")
    _add_splat_input(p)
    _add_view(p)
    p.add_argument("-o", "--output", required=True, help="PNG to write")
    p.add_argument("--raw", help="also write the raw float32 RGBA image (.npy)")
    p.add_argument("--colorbar", action="store_true", help="draw the transfer function's legend")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_dask(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("raycast", help="the exact reference: ray cast a grid to a PNG")
    _add_input(p)
    _add_field(p)
    _add_view(p)
    p.add_argument("--step", type=float, help="segment length along rays (default diagonal/1000)")
    p.add_argument("-o", "--output", required=True, help="PNG to write")
    p.add_argument("--raw", help="also write the raw float32 RGBA image (.npy)")
    p.set_defaults(func=cmd_raycast)

    p = sub.add_parser(
        "compare", help="RMSE, PSNR and SSIM between two images (.npy or PNG), over black and white"
    )
    p.add_argument("a", help="first image")
    p.add_argument("b", help="second image")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--diff", help="write a difference image (PNG)")
    p.add_argument(
        "--background",
        choices=["black", "white", "both"],
        default="both",
        help="composite the RMSE, PSNR and SSIM describe (default both: the worse of the two)",
    )
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser(
        "animate", help="animate a time series, or turn the camera around one solution"
    )
    p.add_argument(
        "files",
        nargs="*",
        help="grid file (PLOT3D, .vts, ...), a .pvd collection, or several .vts files of one "
        "grid; default: the bundled blunt fin",
    )
    p.add_argument(
        "--q", nargs="+", help="PLOT3D solution files, one per step (a quoted glob works)"
    )
    p.add_argument("--f", nargs="+", help="PLOT3D function files, one per step")
    _add_sampling(p)
    _add_view(p)
    p.add_argument("-o", "--output", required=True, help="GIF or MP4 to write")
    p.add_argument(
        "--frames", type=int, default=72, help="frames in a full turn of one solution (default 72)"
    )
    p.add_argument("--fps", type=float, default=24.0, help="frames per second (default 24)")
    p.add_argument("--turn", type=float, help="degrees the camera turns per step of a series")
    p.add_argument(
        "--range",
        default="series",
        help="what the colours span: series (the default: fixed over every step), step, or LO,HI",
    )
    p.add_argument(
        "--adapt-step",
        type=int,
        help="sample for this step's variance (default: the maximum over the steps)",
    )
    p.add_argument("--frames-dir", help="also write frame_0000.png ... into this folder")
    p.add_argument("--raw-dir", help="also write frame_0000.npy ... (raw images) into this folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_dask(p)
    p.set_defaults(func=cmd_animate)

    p = sub.add_parser("view", help="the interactive viewer in the browser (extra: view)")
    p.add_argument(
        "files",
        nargs="*",
        help="grid file or splat set (.npz), a .pvd collection, or several .vts files of one "
        "grid; default: the bundled blunt fin",
    )
    p.add_argument("--q", nargs="+", help="PLOT3D solution file(s); several make a time series")
    p.add_argument("--f", nargs="+", help="PLOT3D function file(s), one per step")
    p.add_argument("--adapt-step", type=int, help="a series' step to sample for (default: all)")
    _add_sampling(p)
    t = p.add_argument_group("transfer function")
    t.add_argument("--tf", help="ParaView-style transfer function file (JSON)")
    t.add_argument("--cmap", help="matplotlib colormap name (default: blue to red)")
    t.add_argument("--opacity", help="opacity control points as x:a,x:a,... (fractions)")
    t.add_argument("--unit-distance", type=float, help="opacity unit distance, world units")
    o = p.add_argument_group("server")
    o.add_argument("--port", type=int, default=8080, help="port to listen on (default 8080)")
    o.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (default 127.0.0.1, this machine only)",
    )
    o.add_argument("--no-browser", action="store_true", help="do not open a browser")
    o.add_argument(
        "--frame-budget",
        type=float,
        default=33.0,
        help="ms a frame may take while the view moves before coarser frames are drawn "
        "(default 33)",
    )
    o.add_argument("--background", default="black", help="black or white (default black)")
    o.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_dask(p)
    p.set_defaults(func=cmd_view, kernel="gaussian", postfilter=0.0, no_ray_normalise=False,
                   paper=False, shade=False, regions=8)  # fmt: skip
    return parser


def check_outputs(args: argparse.Namespace) -> None:
    """Fail before any work when an output file's folder is missing or the name is a
    folder (the writers would fail only at the end, after the resampling)."""
    from .io._atomic import check_writable

    for name in ("output", "raw", "save_camera", "diff"):
        path = getattr(args, name, None)
        if path is not None:
            check_writable(path)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the tool; returns the exit status (0 success, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command != "info":
        prebuilt.seed()  # does nothing unless run() chose the portable target
    if hasattr(args, "scalar"):  # remember whether the user named the field
        args.scalar_given = args.scalar is not None
        args.scalar = args.scalar or "density"
    try:
        check_outputs(args)
        return int(args.func(args))
    except CurvisplatError as exc:
        print(f"curvisplat {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("curvisplat: interrupted", file=sys.stderr)
        return 130


def run() -> None:
    """The console entry point: :func:`main` with numba compiling for the portable
    target of the shipped kernels where the CPU allows it (:mod:`curvisplat.prebuilt`),
    chosen before any kernel module starts numba. Output piped into a reader that stops
    early (``curvisplat info grid.vts | head -3``) ends the tool quietly."""
    prebuilt.select_target()
    try:
        status = main()
        sys.stdout.flush()
    except BrokenPipeError:
        # the reader has gone: send what is still buffered nowhere, without a traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        status = 1
    sys.exit(status)


if __name__ == "__main__":  # pragma: no cover
    run()
