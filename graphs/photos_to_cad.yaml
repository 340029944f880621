name: photos_to_cad
description: "Photos → CAD (seed §4.1): a capture folder (NeRF-synthetic transforms*.json + RGBA photos, or COLMAP sparse/0 + images/) → cameras (the capture's own, or sfm.colmap with params.cameras=sfm) → visual-hull Gaussians → fit to the masked photos (held-out views never trained on) → TSDF mesh (free space bounded to 2 voxels in front of each depth, so views that see through a patchy fit do not carve the part's inside) → crop to the masks' visual hull → repair → primitives → B-rep STEP → metrics and HTML report."
params: {path: tests/data/captures/bracket64/nerf, cameras: photos, background: [0.0, 0.0, 0.0], iterations: 2000, test_every: 8, hull: 128, resolution: 256, rn: 20000, floor: auto}
nodes:
  photos:     {op: images.load, params: {path: "${params.path}", background: "${params.background}"}}
  sfm:        {op: sfm.colmap, inputs: {images: photos}}
  cameras:    {op: cameras.of_images, inputs: {images: "${params.cameras}"}}
  init:       {op: gaussians.from_masks, inputs: {images: "${params.cameras}", cameras: cameras}, params: {resolution: "${params.hull}"}}
  fitted:     {op: fit.gaussians, inputs: {gaussians: init, cameras: cameras, target: "${params.cameras}"},
               params: {iterations: "${params.iterations}", test_every: "${params.test_every}", background: "${params.background}",
                        random_background: true, mask_loss: 0.1, sh_increase_every: 500, densify_from: 200, densify_every: 200, lr_sh: 0.005,
                        max_normal_scale: 0.004, opacity_entropy: 0.01}}
  pred:       {op: render.gaussians, inputs: {gaussians: fitted, cameras: cameras}, params: {background: "${params.background}"}}
  images:     {op: evaluate.images, inputs: {pred: pred, target: "${params.cameras}"}, params: {test_every: "${params.test_every}"}}
  surface:    {op: extract.tsdf, inputs: {gaussians: fitted, cameras: cameras},
               params: {resolution: "${params.resolution}", mode: 3dgs, fill_unseen: false, render_scale: 1.0, free_space_voxels: 2.0, sdf_trunc_voxels: 3.0}}
  carved:     {op: images.crop_to_hull, inputs: {mesh: surface, images: "${params.cameras}"}, params: {floor: "${params.floor}"}}
  repaired:   {op: repair.watertight, inputs: {mesh: carved}}
  rsamples:   {op: reverse.mesh_samples, inputs: {mesh: repaired}, params: {n: "${params.rn}"}}
  primitives: {op: reverse.primitives, inputs: {samples: rsamples}, params: {min_points: 0.002}}
  brep:       {op: reverse.brep, inputs: {primitives: primitives, samples: rsamples}}
  diagnosis:  {op: diagnose.gaussians, inputs: {gaussians: fitted, cameras: cameras}}
  report:     {op: report.html, inputs: {gt: "${params.cameras}", pred: pred, image_metrics: images, diagnostics: diagnosis,
                                         extracted: repaired, samples: rsamples, primitives: primitives, brep: brep},
               params: {title: "splatbridge: photos to CAD"}}
outputs: [fitted, repaired, brep, images, diagnosis, report]
