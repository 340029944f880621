name: photos_cameras
description: "Sweep: the capture's own cameras vs cameras estimated by sfm.colmap, the same photos → Gaussians → fit → TSDF mesh cropped to the masks' hull; held-out PSNR (images) and the mesh's size (surface). Run with -m params.path=DIR."
params: {path: tests/data/captures/bracket64/nerf, cameras: photos, background: [0.0, 0.0, 0.0], iterations: 2000, test_every: 8, hull: 128, resolution: 256}
nodes:
  photos:   {op: images.load, params: {path: "${params.path}", background: "${params.background}"}}
  sfm:      {op: sfm.colmap, inputs: {images: photos}}
  cameras:  {op: cameras.of_images, inputs: {images: "${params.cameras}"}}
  init:     {op: gaussians.from_masks, inputs: {images: "${params.cameras}", cameras: cameras}, params: {resolution: "${params.hull}"}}
  fitted:   {op: fit.gaussians, inputs: {gaussians: init, cameras: cameras, target: "${params.cameras}"},
             params: {iterations: "${params.iterations}", test_every: "${params.test_every}", background: "${params.background}",
                      random_background: true, mask_loss: 0.1, sh_increase_every: 500, densify_from: 200, densify_every: 200, lr_sh: 0.005,
                      max_normal_scale: 0.004, opacity_entropy: 0.01}}
  pred:     {op: render.gaussians, inputs: {gaussians: fitted, cameras: cameras}, params: {background: "${params.background}"}}
  images:   {op: evaluate.images, inputs: {pred: pred, target: "${params.cameras}"}, params: {test_every: "${params.test_every}"}}
  tsdf:     {op: extract.tsdf, inputs: {gaussians: fitted, cameras: cameras}, params: {resolution: "${params.resolution}", mode: 3dgs, fill_unseen: false, render_scale: 1.0,
                                                                           free_space_voxels: 2.0, sdf_trunc_voxels: 3.0}}
  surface:  {op: images.crop_to_hull, inputs: {mesh: tsdf, images: "${params.cameras}"}, params: {floor: auto}}
  diagnosis: {op: diagnose.mesh, inputs: {mesh: surface}}
outputs: [images, diagnosis]
hydra:
  sweeper:
    params:
      params.cameras: photos,sfm
