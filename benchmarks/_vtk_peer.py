"""VTK's projected tetrahedra (``vtkProjectedTetrahedraMapper``) on the same grid, view,
transfer function and image size as ours: the peer the render benchmark measures
against. Offscreen through EGL (Mesa's llvmpipe on a CPU-only machine): the caller sets
``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow`` before vtk is first imported, which
:func:`peer` does if nothing else imported vtk yet."""

from __future__ import annotations

import os
import time

import numpy as np


def _vtk():
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import vtk

    return vtk


class ProjectedTetrahedra:
    """A kept VTK pipeline rendering ``grid``'s ``scalar`` with ``tf`` at ``size``."""

    def __init__(self, grid, scalar: str, tf, width: int, height: int) -> None:
        vtk = _vtk()
        from vtk.util.numpy_support import numpy_to_vtk

        values = grid.field(scalar)
        lo, hi = float(values.min()), float(values.max())
        b = np.asarray(grid.bounds, dtype=float).reshape(3, 2)
        tf = tf.resolve(lo, hi, float(np.linalg.norm(b[:, 1] - b[:, 0])))
        sg = vtk.vtkStructuredGrid()
        sg.SetDimensions(*grid.dims)
        pts = vtk.vtkPoints()
        pts.SetData(
            numpy_to_vtk(
                np.ascontiguousarray(grid.points.transpose(2, 1, 0, 3).reshape(-1, 3)), deep=True
            )
        )
        sg.SetPoints(pts)
        arr = numpy_to_vtk(np.ascontiguousarray(values.transpose(2, 1, 0).ravel()), deep=True)
        arr.SetName(scalar)
        sg.GetPointData().SetScalars(arr)
        tets = vtk.vtkDataSetTriangleFilter()
        tets.SetInputData(sg)
        tets.Update()
        self.n_tets = tets.GetOutput().GetNumberOfCells()
        colour = vtk.vtkColorTransferFunction()
        for x, r, g, bb in tf.rgb_points:
            colour.AddRGBPoint(float(x), float(r), float(g), float(bb))
        opacity = vtk.vtkPiecewiseFunction()
        for x, a in tf.opacity_points:
            opacity.AddPoint(float(x), float(a))
        prop = vtk.vtkVolumeProperty()
        prop.SetColor(colour)
        prop.SetScalarOpacity(opacity)
        prop.SetScalarOpacityUnitDistance(float(tf.opacity_unit_distance))
        prop.SetInterpolationTypeToLinear()
        mapper = vtk.vtkProjectedTetrahedraMapper()
        mapper.SetInputConnection(tets.GetOutputPort())
        volume = vtk.vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(prop)
        self.renderer = vtk.vtkRenderer()
        self.renderer.AddVolume(volume)
        self.renderer.SetBackground(0, 0, 0)
        self.window = vtk.vtkRenderWindow()
        self.window.SetOffScreenRendering(1)
        self.window.SetSize(width, height)
        self.window.AddRenderer(self.renderer)
        self.window_type = type(self.window).__name__

    def set_camera(self, camera) -> None:
        """Our :class:`curvisplat.Camera` (from ``Camera.orbit``) as VTK's camera."""
        view = camera.view_matrix
        rot, eye = view[:3, :3], -view[:3, :3].T @ view[:3, 3]
        up, forward = rot[1], -rot[2]
        cam = self.renderer.GetActiveCamera()
        cam.SetPosition(*eye)
        cam.SetFocalPoint(*(eye + forward))
        cam.SetViewUp(*up)
        p = camera.projection_matrix
        if camera.perspective:
            cam.ParallelProjectionOff()
            cam.SetViewAngle(float(np.degrees(2 * np.arctan(1.0 / p[1, 1]))))
        else:
            cam.ParallelProjectionOn()
            cam.SetParallelScale(float(1.0 / p[1, 1]))
        self.renderer.ResetCameraClippingRange()

    def render(self, camera) -> float:
        """Render one frame with ``camera``; its wall time in seconds (glFinish'd by the
        read-back of the image, so the GPU emulation's work is counted)."""
        vtk = _vtk()
        self.set_camera(camera)
        t0 = time.perf_counter()
        self.window.Render()
        grab = vtk.vtkWindowToImageFilter()
        grab.SetInput(self.window)
        grab.ReadFrontBufferOff()
        grab.Update()
        return time.perf_counter() - t0
