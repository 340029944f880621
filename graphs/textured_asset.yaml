name: textured_asset
description: Load a textured GLB/glTF/OBJ (default a shipped oak-textured crate), sample it, start Gaussians with the texture's colours (SH DC), fit them to lit ray-cast renders of the textured mesh (every 4th view held out), score the start against unlit renders and the fit on the held-out views; the fitted Gaussians are written as a 3DGS PLY (outputs/fitted/). The start is rendered with the rasteriser's opacity compensation of its 0.3 px² low-pass (gsplat 'antialiased'), which keeps the initial splats' outlines from dilating; params.antialiased=true does the same for the fit and its render (then view the PLY with an antialiased renderer).
params: {asset: graphs/assets/textured_crate.glb, n: 20000, views: 32, size: 128, iterations: 1500, test_every: 4, seed: 0, antialiased: false}
nodes:
  mesh:     {op: mesh.load, params: {path: "${params.asset}"}}
  samples:  {op: sample.poisson_disk, inputs: {mesh: mesh}, params: {n: "${params.n}", seed: "${params.seed}"}}
  init:     {op: gaussians.from_samples, inputs: {samples: samples}, params: {sh_degree: 0}}
  cameras:  {op: cameras.orbit, inputs: {target: mesh}, params: {n_views: "${params.views}", width: "${params.size}", height: "${params.size}"}}
  albedo:   {op: render.mesh, inputs: {mesh: mesh, cameras: cameras}, params: {light: none, supersample: 2}}
  gt:       {op: render.mesh, inputs: {mesh: mesh, cameras: cameras}, params: {light: fixed, supersample: 2}}
  start:    {op: render.gaussians, inputs: {gaussians: init, cameras: cameras}, params: {antialiased: true}}
  start_score: {op: evaluate.images, inputs: {pred: start, target: albedo}, params: {mask: true}}
  fitted:
    op: fit.gaussians
    inputs: {gaussians: init, cameras: cameras, target: gt, mesh: mesh}
    params: {iterations: "${params.iterations}", test_every: "${params.test_every}", sh_degree: 0, densify_from: 200, densify_every: 200, seed: "${params.seed}", antialiased: "${params.antialiased}"}
  pred:     {op: render.gaussians, inputs: {gaussians: fitted, cameras: cameras}, params: {antialiased: "${params.antialiased}"}}
  score:    {op: evaluate.images, inputs: {pred: pred, target: gt}, params: {mask: true, test_every: "${params.test_every}"}}
outputs: [fitted, start_score, score]
