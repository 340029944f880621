name: bridge
description: "The full bridge: planetary gearbox CAD → mesh with part ids → blue-noise samples → Gaussians → fit to mesh renders → TSDF mesh → repair → primitives → B-rep STEP → metrics, diagnostics, HTML report."
params: {n: 20000, views: 24, size: 128, iterations: 1000, test_every: 4, resolution: 256, rn: 20000}
nodes:
  cad:        {op: cad.template, params: {template: planetary_gearbox}}
  mesh:       {op: cad.tessellate, inputs: {cad: cad}}
  samples:    {op: sample.poisson_disk, inputs: {mesh: mesh}, params: {n: "${params.n}"}}
  init:       {op: gaussians.from_samples, inputs: {samples: samples}, params: {sh_degree: 1}}
  cameras:    {op: cameras.orbit, inputs: {target: mesh}, params: {n_views: "${params.views}", width: "${params.size}", height: "${params.size}"}}
  gt:         {op: render.mesh, inputs: {mesh: mesh, cameras: cameras}, params: {supersample: 2}}
  fitted:     {op: fit.gaussians, inputs: {gaussians: init, cameras: cameras, target: gt, mesh: mesh},
               params: {iterations: "${params.iterations}", test_every: "${params.test_every}", mesh_attraction: 1.0, sh_increase_every: 150,
                        antialiased: true}}  # issue 18: the 0.3 px² low-pass no longer dilates outlines (+1.1 dB held out, F@0.5 % 0.86 -> 0.90)
  pred:       {op: render.gaussians, inputs: {gaussians: fitted, cameras: cameras}, params: {antialiased: true}}
  images:     {op: evaluate.images, inputs: {pred: pred, target: gt}, params: {test_every: "${params.test_every}", mask: true}}
  # the fitted Gaussians start on CAD samples and mesh_attraction keeps them there: where views graze or miss the
  # gear flanks, their own disks (nearest-point SDF, weight 30 views) carry the surface (issue 18)
  surface:    {op: extract.tsdf, inputs: {gaussians: fitted, cameras: cameras},
               params: {resolution: "${params.resolution}", mode: 3dgs, render_scale: 2, antialiased: true,
                        unseen_views: 12, seen_tol_voxels: 1.5, unseen_min_opacity: 0.15, unseen_sdf: nearest,
                        unseen_weight: 30, unseen_band_voxels: 2}}
  cleaned:    {op: repair.remove_small_components, inputs: {mesh: surface}}
  repaired:   {op: repair.watertight, inputs: {mesh: cleaned}}
  geometry:   {op: evaluate.mesh, inputs: {pred: repaired, reference: mesh}}
  rsamples:   {op: reverse.mesh_samples, inputs: {mesh: repaired}, params: {n: "${params.rn}"}}
  primitives: {op: reverse.primitives, inputs: {samples: rsamples}, params: {min_points: 0.002}}
  # each gear is a prism: its mid-height profile (lines, arcs, B-spline flanks) extruded, one closed solid per part;
  # parts that are not prisms go through reverse.brep's General Fuse path on their primitives (issue 17)
  brep:       {op: reverse.prisms, inputs: {mesh: repaired, primitives: primitives, samples: rsamples}}
  prim_score: {op: evaluate.primitives, inputs: {primitives: primitives, samples: rsamples, reference: mesh}}
  diagnosis:  {op: diagnose.gaussians, inputs: {gaussians: fitted, reference: mesh, cameras: cameras}}
  report:     {op: report.html, inputs: {gt: gt, pred: pred, image_metrics: images, mesh_metrics: geometry,
                                         primitive_metrics: prim_score, diagnostics: diagnosis, reference: mesh,
                                         extracted: repaired, samples: rsamples, primitives: primitives, brep: brep},
               params: {title: "splatbridge bridge: planetary gearbox"}}
outputs: [fitted, repaired, brep, images, geometry, prim_score, diagnosis, report]
