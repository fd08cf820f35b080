"""The SPEC's displacement map as Blender's Cycles bakes it: a third-party
ray-casting baker to check `dispbake verify` against.

    blender -b --factory-startup -P tools/blender_bake.py -- \
        --high HIGH.obj --low LOW.obj --size 256 [--max-dist D] --out map.exr
        [--format exr|tiff16|png16] [--srgb] [--smooth]

Three bakes onto the low mesh (flat shaded, axes as in the files):
selected-to-active POSITION with cage extrusion D and max ray distance 2D
(the first hit of a ray from p + D N along -N, as SPEC 5's ray form), the
low mesh's own POSITION (p) and its object-space NORMAL (N). The
displacement is (hit - p) . N. The EXR has channels R = G = B = the
displacement in world units, and A = 1 where the ray hit (0 elsewhere): read
it with `dispbake verify --channel R --mask-channel A`. With `--format
tiff16`, a 16-bit RGBA TIFF of the same channels, R = G = B the
displacement as a fraction of [-D, D] (`(d + D) / 2D`); with `--format
png16`, a 16-bit RGBA PNG of the same. With `--srgb`, those fractions go out
through Blender's sRGB display transform (the Standard view), as a map does
that is saved with colour management left on: read it with `dispbake verify
--srgb`.
"""
import argparse
import sys

import bpy
import numpy as np

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
ap = argparse.ArgumentParser()
ap.add_argument("--high", required=True)
ap.add_argument("--low", required=True)
ap.add_argument("--size", type=int, default=256)
ap.add_argument("--max-dist", type=float, default=None)
ap.add_argument("--out", required=True)
ap.add_argument("--format", choices=["exr", "tiff16", "png16"], default="exr")
# The mistake of saving a map as colour: the sRGB transfer on the way out.
ap.add_argument("--srgb", action="store_true")
# Most bakers' default: rays along the low mesh's interpolated normals, not
# SPEC 5's flat face normal (another map; see the README).
ap.add_argument("--smooth", action="store_true")
a = ap.parse_args(argv)

bpy.ops.wm.read_factory_settings(use_empty=True)


def load(path):
    before = set(bpy.data.objects)
    bpy.ops.wm.obj_import(filepath=path, forward_axis="Y", up_axis="Z")
    (new,) = set(bpy.data.objects) - before
    return new


high = load(a.high)
low = load(a.low)
co = np.array([v.co[:] for v in high.data.vertices], dtype=np.float64)
D = a.max_dist if a.max_dist is not None else 0.02 * float(np.linalg.norm(co.max(0) - co.min(0)))
for poly in low.data.polygons:
    poly.use_smooth = a.smooth

scene = bpy.context.scene
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.samples = 1
# This build has no OpenImageDenoise: with denoising on (the default) every
# bake came back empty.
scene.cycles.use_denoising = False
n = a.size
image = bpy.data.images.new("bake", n, n, float_buffer=True, alpha=True)
image.colorspace_settings.name = "Non-Color"
mat = bpy.data.materials.new("bake")
mat.use_nodes = True
node = mat.node_tree.nodes.new("ShaderNodeTexImage")
node.image = image
mat.node_tree.nodes.active = node
low.data.materials.clear()
low.data.materials.append(mat)


def bake(kind, to_active, **kw):
    # The image is cleared by the bake (alpha 0); what it writes has alpha
    # 1. (Pixels set beforehand through `pixels` came back as zeros.)
    bpy.ops.object.select_all(action="DESELECT")
    if to_active:
        high.select_set(True)
    low.select_set(True)
    bpy.context.view_layer.objects.active = low
    bpy.ops.object.bake(type=kind, use_selected_to_active=to_active, cage_extrusion=D,
                        max_ray_distance=2 * D, margin=0, use_clear=True,
                        target="IMAGE_TEXTURES", **kw)
    buf = np.empty(n * n * 4, dtype=np.float32)
    image.pixels.foreach_get(buf)
    return buf.reshape(n * n, 4)


hit = bake("POSITION", True)
p = bake("POSITION", False)
normal = bake("NORMAL", False, normal_space="OBJECT")
# A ray that misses leaves the low mesh's own position: the hit is then p.
covered = (hit[:, 3] > 0) & (p[:, 3] > 0) & (normal[:, 3] > 0)
covered &= np.any(hit[:, :3] != p[:, :3], axis=1)
normal = normal * 2.0 - 1.0
d = np.sum((hit[:, :3] - p[:, :3]) * normal[:, :3], axis=1)
ok = covered & np.isfinite(d) & (np.abs(d) <= D * (1 + 1e-6))
d = np.where(ok, d, 0.0).astype(np.float32)
out = np.stack([d, d, d, ok.astype(np.float32)], axis=1).reshape(-1)
result = bpy.data.images.new("displacement", n, n, float_buffer=True, alpha=True)
# A colour image (not Non-Color data) where --srgb: the display transform
# applies to it on the way out.
result.colorspace_settings.name = "Linear" if a.srgb else "Non-Color"
result.pixels.foreach_set(out)
settings = scene.render.image_settings
settings.color_mode = "RGBA"
if a.format == "exr":
    settings.file_format = "OPEN_EXR"
    settings.color_depth = "32"
    settings.exr_codec = "ZIP"
else:
    # 16-bit fractions of [-D, D], as a PNG16 of the project's; no view or
    # display transform on the way out, but with --srgb the sRGB one.
    out[0::4] = out[1::4] = out[2::4] = (out[0::4] + D) / (2 * D)
    result.pixels.foreach_set(out)
    scene.view_settings.view_transform = "Standard"
    scene.display_settings.display_device = "sRGB" if a.srgb else "None"
    settings.color_depth = "16"
    if a.format == "tiff16":
        settings.file_format = "TIFF"
        settings.tiff_codec = "DEFLATE"
    else:
        settings.file_format = "PNG"
        settings.compression = 100
result.save_render(a.out, scene=scene)
print(f"blender_bake: {n}x{n}, D = {D}, {int(ok.sum())} texels hit -> {a.out}")
