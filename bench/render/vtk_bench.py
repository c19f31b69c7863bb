#!/usr/bin/env python3
"""VTK's CPU ray caster (vtkFixedPointVolumeRayCastMapper) on a raw float32 cube, with skybrick's
default view and transfer function, for bench/render/render_compare.sh.

    xvfb-run -a python3 bench/render/vtk_bench.py [--opacity A] CUBE.raw NX NY NZ VMIN VMAX MODE [WIDTH HEIGHT] [OUT.png]

MODE is composite or mip. The camera is skybrick's default (docs/rendering.md): centre = the cube's
centre, eye along (1, -2, 1.5) at the distance where the bounding sphere fits the smaller field of
view (30 degrees vertical), up = +z. Voxel (i, j, k) is centred at (i + 0.5, j + 0.5, k + 0.5).
Colour: grey from VMIN to VMAX; opacity: 0 at VMIN rising linearly to A (0.05) per voxel at VMAX
(skybrick's default; opaque for MIP, which VTK weights by opacity), sample distance 0.5 voxel. Prints one JSON line: setup_ms (loading into
VTK), first_ms and warm_ms (median of 3).
"""
import json
import math
import sys
import time

import numpy as np
import vtk
from vtk.util import numpy_support


def main():
    opacity_max = 0.05
    if len(sys.argv) > 2 and sys.argv[1] == "--opacity":
        opacity_max = float(sys.argv[2])
        del sys.argv[1:3]
    if len(sys.argv) < 8:
        print(__doc__, file=sys.stderr)
        return 2
    path = sys.argv[1]
    nx, ny, nz = (int(v) for v in sys.argv[2:5])
    vmin, vmax = float(sys.argv[5]), float(sys.argv[6])
    mode = sys.argv[7]
    width = int(sys.argv[8]) if len(sys.argv) > 8 else 1385
    height = int(sys.argv[9]) if len(sys.argv) > 9 else 500
    out = sys.argv[10] if len(sys.argv) > 10 else None

    t_setup = time.perf_counter()
    data = np.fromfile(path, dtype="<f4", count=nx * ny * nz)
    data = np.nan_to_num(data, nan=vmin)  # VTK has no blank; below vmin is transparent
    image = vtk.vtkImageData()
    image.SetDimensions(nx, ny, nz)
    image.SetOrigin(0.5, 0.5, 0.5)
    image.SetSpacing(1, 1, 1)
    arr = numpy_support.numpy_to_vtk(data, deep=False, array_type=vtk.VTK_FLOAT)
    image.GetPointData().SetScalars(arr)

    color = vtk.vtkColorTransferFunction()
    color.AddRGBPoint(vmin, 0, 0, 0)
    color.AddRGBPoint(vmax, 1, 1, 1)
    opacity = vtk.vtkPiecewiseFunction()
    if mode == "mip":  # VTK multiplies the maximum's colour by its opacity: keep it opaque
        opacity.AddPoint(vmin, 1.0)
        opacity.AddPoint(vmax, 1.0)
    else:
        opacity.AddPoint(vmin, 0.0)
        opacity.AddPoint(vmax, opacity_max)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    prop.SetScalarOpacityUnitDistance(1.0)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()

    mapper = vtk.vtkFixedPointVolumeRayCastMapper()
    mapper.SetInputData(image)
    mapper.SetSampleDistance(0.5)
    mapper.SetInteractiveSampleDistance(0.5)
    mapper.SetImageSampleDistance(1.0)
    mapper.AutoAdjustSampleDistancesOff()
    mapper.SetNumberOfThreads(2)
    if mode == "mip":
        mapper.SetBlendModeToMaximumIntensity()
    else:
        mapper.SetBlendModeToComposite()

    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    ren = vtk.vtkRenderer()
    ren.AddVolume(volume)
    ren.SetBackground(0, 0, 0)
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.AddRenderer(ren)
    win.SetSize(width, height)

    cam = ren.GetActiveCamera()
    mid = (nx / 2, ny / 2, nz / 2)
    radius = 0.5 * math.sqrt(nx * nx + ny * ny + nz * nz)
    fov = 30.0
    tan_half = math.tan(math.radians(fov / 2))
    aspect = width / height
    half_min = math.atan(tan_half * min(1.0, aspect))
    dist = radius / math.sin(half_min)
    d = np.array([1.0, -2.0, 1.5])
    d /= np.linalg.norm(d)
    cam.SetFocalPoint(*mid)
    cam.SetPosition(*(np.array(mid) + d * dist))
    cam.SetViewUp(0, 0, 1)
    cam.SetViewAngle(fov)
    ren.ResetCameraClippingRange()
    setup_ms = (time.perf_counter() - t_setup) * 1e3

    t = time.perf_counter()
    win.Render()
    first_ms = (time.perf_counter() - t) * 1e3
    warm = []
    for _ in range(3):
        volume.Modified()
        t = time.perf_counter()
        win.Render()
        warm.append((time.perf_counter() - t) * 1e3)
    warm.sort()
    if out:
        w2i = vtk.vtkWindowToImageFilter()
        w2i.SetInput(win)
        w2i.Update()
        png = vtk.vtkPNGWriter()
        png.SetFileName(out)
        png.SetInputConnection(w2i.GetOutputPort())
        png.Write()
    print(json.dumps({"vtk": vtk.vtkVersion.GetVTKVersion(), "mode": mode, "width": width,
                      "height": height, "setup_ms": round(setup_ms, 1), "first_ms": round(first_ms, 1),
                      "warm_ms": round(warm[1], 1)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
