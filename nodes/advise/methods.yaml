# splatbridge methods database (validated by nodes/advise/methods.py on load).
#
# venue_checked: true  -> venue/year confirmed against the public page in `reference` (Dec 2026 look-up)
# venue_checked: false -> taken from the seed's tables and not confirmed; shown as "(seed, unverified)"
# speed_class: time to produce the output (classes: realtime < 1 s, fast < 1 min, medium < 15 min,
#   slow < 2 h, offline longer); rendering_speed: how fast the output renders.
# quality_class: geometric quality of the output surface (not_applicable when it has none).
# implemented_by: a splatbridge op, "graph:<name>" for a graph in graphs/, or "not implemented".
methods:

# ---------------------------------------------------------------- Gaussian representations
- name: 3DGS
  aliases: [3D Gaussian Splatting, Gaussian Splatting]
  category: gaussian_representation
  venue: SIGGRAPH (ACM TOG)
  year: 2023
  venue_checked: true
  reference: "Kerbl et al., 3D Gaussian Splatting for Real-Time Radiance Field Rendering, ACM TOG 42(4)"
  summary: Anisotropic 3D Gaussians with SH colour, optimised through a differentiable tile rasteriser.
  input: [images]
  output: [3dgs]
  speed_class: slow
  processing_time: "~30-45 min per scene on a GPU (seed); CPU here: minutes for small objects"
  rendering_speed: realtime
  quality_class: medium
  rendering_quality: very_high
  difficulty: medium
  code: open
  best_for: Novel view synthesis where appearance matters more than geometry.
  strengths: [highest visual fidelity at real-time rates, simple explicit primitives, huge tool ecosystem]
  weaknesses: [no surface, thick/blobby geometry, floaters off the surface, DTU Chamfer 1.96 mm (published)]
  key_parameters: {sh_degree: "3 (start at 0, raise every 1000 it)", densify_grad_threshold: "2e-4", prune_opacity: "0.005", iterations: "30000"}
  implemented_by: fit.gaussians

- name: 2DGS
  aliases: [2D Gaussian Splatting, surfels]
  category: gaussian_representation
  venue: SIGGRAPH
  year: 2024
  venue_checked: true
  reference: "Huang et al., 2D Gaussian Splatting for Geometrically Accurate Radiance Fields, arXiv 2403.17888"
  summary: Oriented planar Gaussian disks rendered by exact ray-splat intersection; depth-distortion and normal-consistency losses.
  input: [images]
  output: [2dgs, mesh]
  speed_class: slow
  processing_time: "~30 min per scene (seed)"
  rendering_speed: realtime
  quality_class: very_high
  rendering_quality: high
  difficulty: medium
  code: open
  best_for: A mesh from images (3D printing, simulation) while keeping real-time rendering.
  strengths: [view-consistent depth and normals, DTU Chamfer 0.80 mm (published), TSDF extraction is clean]
  weaknesses: [slightly lower PSNR than 3DGS, sensitive to initialisation, training costlier than 3DGS]
  key_parameters: {tsdf_voxel: "0.004 of a unit-scaled scene", sdf_trunc: "5 voxels", depth_trunc: "3.0", lambda_normal: "0.05", lambda_dist: "100 (bounded scenes)", splatbridge: "render.gaussians mode: surfel (ray-splat intersection, distortion and depth-normal outputs) + extract.surfels; fit.gaussians does not train in surfel mode yet"}
  implemented_by: render.gaussians

- name: 2D-SuGaR
  aliases: [2DSuGaR]
  category: mesh_gaussian_hybrid
  venue: arXiv
  year: 2026
  venue_checked: true
  reference: "2D-SuGaR: Surface-Aware Gaussian Splatting for Geometrically Accurate Mesh Reconstruction, arXiv 2605.00569"
  summary: 2DGS initialised and regularised with monocular depth/normal priors, clustering-based pruning, then SuGaR-like joint mesh-Gaussian refinement.
  input: [images]
  output: [mesh, 3dgs]
  speed_class: slow
  rendering_speed: realtime
  quality_class: very_high
  rendering_quality: high
  difficulty: high
  code: unknown
  best_for: Most accurate meshes from images when pretrained depth/normal priors are available.
  strengths: [DTU Chamfer 0.67 (reported in the paper), no SfM dependence for initialisation]
  weaknesses: [needs pretrained monocular priors, two-stage pipeline, code availability unknown]
  key_parameters: {}
  implemented_by: not implemented

- name: SuGaR
  aliases: [Surface-Aligned Gaussian Splatting]
  category: mesh_gaussian_hybrid
  venue: CVPR
  year: 2024
  venue_checked: true
  reference: "Guedon & Lepetit, SuGaR: Surface-Aligned Gaussian Splatting for Efficient 3D Mesh Reconstruction and High-Quality Mesh Rendering"
  summary: Regularise 3DGS towards flat surface-aligned Gaussians, sample a density level set, Poisson-reconstruct, optionally bind Gaussians to the mesh.
  input: [3dgs, images]
  output: [mesh, 3dgs]
  speed_class: medium
  processing_time: "minutes after a 3DGS fit (seed: ~1 min extraction)"
  rendering_speed: realtime
  quality_class: high
  rendering_quality: high
  difficulty: medium
  code: open
  best_for: Getting an editable mesh out of an existing 3DGS model quickly.
  strengths: [works from standard 3DGS, fast extraction, DTU Chamfer 1.33 mm (published)]
  weaknesses: [Poisson smooths sharp CAD edges, level choice is heuristic, floaters must be pruned first]
  key_parameters: {prune_opacity: "0.5", level: "0.3", poisson_depth: "10", density_trim: "10 % lowest"}
  implemented_by: extract.poisson

- name: MaGS
  aliases: [Mesh-adsorbed Gaussian Splatting]
  category: mesh_gaussian_hybrid
  venue: ICCV
  year: 2025
  venue_checked: true
  reference: "Ma et al., MaGS: Reconstructing and Simulating Dynamic 3D Objects with Mesh-adsorbed Gaussian Splatting, arXiv 2406.01593"
  summary: Gaussians roam near a mesh (bound by face + barycentrics + offset); deform the mesh and the Gaussians follow.
  input: [video, mesh]
  output: [3dgs, mesh]
  speed_class: slow
  rendering_speed: realtime
  quality_class: high
  rendering_quality: high
  difficulty: high
  code: open
  best_for: Animated or deformable objects (robot arms, soft bodies) rendered with Gaussians.
  strengths: [mesh is the deformation handle, compatible with ARAP/SMPL/physics priors]
  weaknesses: [quality bounded by the proxy mesh topology, learned deformation nets for the full method]
  key_parameters: {binding: "face id + barycentrics + normal offset", max_offset: "a few % of local edge length"}
  implemented_by: gaussians.bind_to_mesh

- name: UniMGS
  aliases: [Unified Mesh-Gaussian Splatting]
  category: mesh_gaussian_hybrid
  venue: AAAI
  year: 2026
  venue_checked: false
  reference: "Xiao et al., UniMGS: Unifying Mesh and 3D Gaussian Splatting with Single-Pass Rasterization and Proxy-Based Deformation, arXiv 2601.19233"
  summary: Single-pass anti-aliased rasterisation of triangles and Gaussians with correct occlusion/transparency; Gaussian-centric proxy-mesh binding.
  input: [mesh, 3dgs]
  output: [images, 3dgs]
  speed_class: realtime
  rendering_speed: realtime
  quality_class: not_applicable
  rendering_quality: high
  difficulty: high
  code: unknown
  best_for: Scenes mixing CAD meshes and Gaussian assets (game/robotics pipelines).
  strengths: [exact mesh/Gaussian occlusion in one pass, robust deformation via proxy mesh]
  weaknesses: [needs a custom rasteriser, venue AAAI'26 only per the seed, occlusion is a hard depth test (no gradient across the mesh surface)]
  key_parameters: {mesh_occlusion: "mesh depth buffer and colour composited with the Gaussians in one pass (render.hybrid)"}
  implemented_by: render.hybrid

- name: Vol3DGS
  aliases: [Volumetrically Consistent 3D Gaussian Rasterization]
  category: gaussian_representation
  venue: CVPR
  year: 2025
  venue_checked: true
  reference: "Talegaonkar et al., Volumetrically Consistent 3D Gaussian Rasterization, arXiv 2412.03378"
  summary: Alpha from the analytic transmittance of each 3D Gaussian along the ray instead of the splatting approximation.
  input: [images]
  output: [3dgs]
  speed_class: slow
  rendering_speed: realtime
  quality_class: medium_high
  rendering_quality: very_high
  difficulty: medium
  code: open
  best_for: Opaque surfaces with fewer Gaussians; tomography.
  strengths: [physically closer to volume rendering, better SSIM/LPIPS than 3DGS, works for CT]
  weaknesses: [custom rasteriser, still no explicit surface]
  key_parameters: {}
  implemented_by: not implemented

- name: MeshGS
  aliases: [Mesh-Aligned Gaussian Splatting]
  category: mesh_gaussian_hybrid
  venue: ACCV
  year: 2024
  venue_checked: true
  reference: "Choi et al., MeshGS: Adaptive Mesh-Aligned Gaussian Splatting for High-Quality Rendering, arXiv 2410.08941"
  summary: Gaussians initialised at triangle centroids; tightly-bound ones flattened onto the mesh, loosely-bound ones fix mesh errors.
  input: [mesh, images]
  output: [3dgs]
  speed_class: slow
  rendering_speed: realtime
  quality_class: medium_high
  rendering_quality: high
  difficulty: medium
  code: unknown
  best_for: Rendering reconstructed meshes with Gaussian appearance.
  strengths: [30 % fewer Gaussians than 3DGS (reported), +1.3 dB over mesh-based GS outdoors (reported)]
  weaknesses: [needs a decent mesh first (BakedSDF in the paper), distance threshold is scene-dependent]
  key_parameters: {init: "one Gaussian per face centroid", bind_distance: "distance threshold tight vs loose"}
  implemented_by: gaussians.from_mesh_faces

- name: Mesh2Splat
  aliases: [Mesh2Splat-style conversion, mesh2splat]
  category: mesh_to_gaussians
  venue: open-source (EA SEED)
  year: 2025
  venue_checked: true
  reference: "github.com/electronicarts/mesh2splat (Scolari, 2025; extends a 2024 Master's thesis)"
  summary: Direct mesh-to-3DGS conversion in seconds, no optimisation - Gaussians placed on the surface, flattened along the normal, colours/materials from the mesh.
  input: [mesh]
  output: [3dgs]
  speed_class: fast
  processing_time: seconds
  rendering_speed: realtime
  quality_class: high
  rendering_quality: medium
  difficulty: low
  code: open
  best_for: Turning CAD/game meshes into splats quickly when the geometry is already known.
  strengths: [seconds instead of a 30-45 min fit, exact geometry, no cameras needed]
  weaknesses: [no view-dependent appearance learnt, quality depends on sampling density, seams on curved faces]
  key_parameters: {scale_init: "[sqrt(A)/2, sqrt(A)/2, 0.01]", opacity: "~1 (logit 4.6)", sh_degree: "0"}
  implemented_by: gaussians.from_samples

# ---------------------------------------------------------------- surface extraction
- name: NeuS2
  aliases: []
  category: surface_extraction
  venue: ICCV
  year: 2023
  venue_checked: true
  reference: "Wang et al., NeuS2: Fast Learning of Neural Implicit Surfaces for Multi-view Reconstruction (vcai.mpi-inf.mpg.de/projects/NeuS2)"
  summary: Neural SDF with multi-resolution hash encoding trained by volume rendering; mesh by marching cubes.
  input: [images]
  output: [sdf, mesh]
  speed_class: medium
  processing_time: "minutes on a GPU (paper); the seed quotes ~2 h for NeuS-class methods; fit.sdf: minutes on 2 CPU cores at 128², 24 views (benchmarks/results/extract.md, SDF section)"
  rendering_speed: slow
  quality_class: high
  rendering_quality: medium
  difficulty: high
  code: open
  best_for: Watertight, smooth meshes from images when training time is acceptable.
  strengths: [watertight SDF surfaces, handles dynamic sequences]
  weaknesses: [CUDA-only implementation, slow rendering, smooths thin features]
  key_parameters: {mc_resolution: "512"}
  implemented_by: fit.sdf

- name: Marching Gaussians
  aliases: [Gaussian opacity level set]
  category: surface_extraction
  venue: preprint
  year: unknown
  venue_checked: false
  reference: unknown
  summary: Iso-surface of the Gaussian opacity/density field extracted directly (marching cubes/tetrahedra on the field).
  input: [3dgs]
  output: [mesh]
  speed_class: medium
  processing_time: "~5 min (seed)"
  rendering_speed: not_applicable
  quality_class: medium
  rendering_quality: not_applicable
  difficulty: medium
  code: unknown
  best_for: A quick mesh from Gaussians without rendering depth maps.
  strengths: [no cameras needed, single pass over the field]
  weaknesses: [level choice is heuristic, thick Gaussians give inflated surfaces, floaters become blobs]
  key_parameters: {level: "0.3 (SuGaR density level)", grid: "256^3 cropped to the bbox"}
  implemented_by: extract.opacity_levelset

- name: TSDF-3DGS
  aliases: [TSDF fusion of Gaussian depth]
  category: surface_extraction
  venue: technique
  year: unknown
  venue_checked: false
  reference: "TSDF fusion (Curless & Levoy 1996) applied to rendered Gaussian depth maps, as in the 2DGS code"
  summary: Render depth from many views, fuse into a truncated SDF volume, marching cubes.
  input: [3dgs, images]
  output: [tsdf, mesh]
  speed_class: fast
  processing_time: "~2 min (seed); 0.3-0.5 s for 48 depth maps at 256^3 with Open3D here (DESIGN)"
  rendering_speed: not_applicable
  quality_class: high
  rendering_quality: not_applicable
  difficulty: low
  code: open
  best_for: Default mesh extraction from surfel/2DGS renders of bounded objects.
  strengths: [robust to floaters seen by few views, bounded memory with chunking, scale-aware defaults]
  weaknesses: [holes where coverage is poor, voxel size limits detail, expected depth blurs edges]
  key_parameters: {voxel_size: "0.004 of a unit-scaled scene", sdf_trunc: "5 voxels", depth_trunc: "3.0", keep: "largest clusters"}
  implemented_by: extract.tsdf

- name: Poisson-3DGS
  aliases: [Poisson 3DGS]
  category: surface_extraction
  venue: technique
  year: unknown
  venue_checked: false
  reference: "screened Poisson reconstruction applied to points+normals taken from Gaussians / rendered depth"
  summary: Oriented points from Gaussian centres/disk normals or back-projected depth, screened Poisson reconstruction.
  input: [3dgs]
  output: [mesh]
  speed_class: medium
  processing_time: "~10 min (seed)"
  rendering_speed: not_applicable
  quality_class: medium
  rendering_quality: not_applicable
  difficulty: low
  code: open
  best_for: Watertight meshes from surfel Gaussians with reliable normals.
  strengths: [watertight output, fills small holes]
  weaknesses: [bulges where normals are wrong, closes genuine openings, smooths sharp edges]
  key_parameters: {depth: "10", density_trim: "10 % lowest"}
  implemented_by: graph:gaussians_to_mesh

- name: Marching Cubes
  aliases: [MC]
  category: surface_extraction
  venue: SIGGRAPH
  year: 1987
  venue_checked: true
  reference: "Lorensen & Cline, Marching Cubes: A High Resolution 3D Surface Construction Algorithm"
  summary: Triangulates the iso-surface of a scalar grid cell by cell.
  input: [tsdf, sdf, voxels]
  output: [mesh]
  speed_class: fast
  processing_time: "0.2-0.3 s at 256^3, 1.4 s at 512^3 (scikit-image, DESIGN)"
  rendering_speed: not_applicable
  quality_class: medium_high
  rendering_quality: not_applicable
  difficulty: low
  code: open
  best_for: Any grid-to-mesh step (TSDF, SDF, density).
  strengths: [fast, simple, watertight for closed fields]
  weaknesses: [staircase/bumps at low resolution, rounds sharp edges, many small triangles]
  key_parameters: {resolution: "256^3 (512^3 if bumpy)", level: "0 for SDF"}
  implemented_by: extract.tsdf

- name: Poisson
  aliases: [Poisson Reconstruction, Screened Poisson]
  category: surface_extraction
  venue: SGP
  year: 2006
  venue_checked: true
  reference: "Kazhdan, Bolitho & Hoppe, Poisson Surface Reconstruction (SGP 2006); screened variant ToG 2013"
  summary: Fits an indicator function whose gradient matches the oriented point normals; iso-surface it.
  input: [points]
  output: [mesh]
  speed_class: fast
  rendering_speed: not_applicable
  quality_class: medium_high
  rendering_quality: not_applicable
  difficulty: low
  code: open
  best_for: Watertight meshes from dense oriented samples.
  strengths: [watertight, robust to noise, fills holes]
  weaknesses: [needs consistent normals, hallucinates surface in gaps, smooths edges]
  key_parameters: {depth: "10", density_trim: "10 % lowest"}
  implemented_by: extract.poisson

- name: Ball-Pivoting
  aliases: [BPA]
  category: surface_extraction
  venue: IEEE TVCG
  year: 1999
  venue_checked: true
  reference: "Bernardini et al., The Ball-Pivoting Algorithm for Surface Reconstruction"
  summary: A ball rolls over the points and spans a triangle wherever it touches three.
  input: [points]
  output: [mesh]
  speed_class: fast
  rendering_speed: not_applicable
  quality_class: medium
  rendering_quality: not_applicable
  difficulty: low
  code: open
  best_for: Interpolating meshes from uniform, noise-free samples (CAD sampling).
  strengths: [keeps sharp features and the input points, no smoothing]
  weaknesses: [holes where spacing exceeds the ball, sensitive to noise, not watertight]
  key_parameters: {radii: "1x, 2x, 4x mean sample spacing"}
  implemented_by: extract.ball_pivoting

- name: Delaunay
  aliases: [Delaunay-based, Delaunay tetrahedralisation]
  category: surface_extraction
  venue: classic
  year: unknown
  venue_checked: false
  reference: "Delaunay 1934; surface extraction from the tetrahedralisation (alpha shapes, Cocone, graph-cut labelling - a family of methods)"
  summary: Tetrahedralise the points and extract the boundary between inside and outside cells.
  input: [points]
  output: [mesh]
  speed_class: medium
  rendering_speed: not_applicable
  quality_class: medium
  rendering_quality: not_applicable
  difficulty: medium
  code: open
  best_for: Interpolating surfaces with provable sampling guarantees.
  strengths: [interpolates the samples, watertight with graph-cut labelling]
  weaknesses: [slow on large clouds, noise creates slivers]
  key_parameters: {}
  implemented_by: not implemented

- name: DMTet
  aliases: [Deep Marching Tetrahedra, Neural Mesh]
  category: surface_extraction
  venue: NeurIPS
  year: 2021
  venue_checked: true
  reference: "Shen et al., Deep Marching Tetrahedra: a Hybrid Representation for High-Resolution 3D Shape Synthesis"
  summary: SDF on a deformable tetrahedral grid with differentiable marching tetrahedra.
  input: [voxels, points, images]
  output: [mesh]
  speed_class: slow
  rendering_speed: not_applicable
  quality_class: high
  rendering_quality: not_applicable
  difficulty: high
  code: open
  best_for: Optimising a mesh end-to-end against images or point clouds.
  strengths: [differentiable topology, sharp details]
  weaknesses: [needs training, memory-hungry grids]
  key_parameters: {tet_grid: "128"}
  implemented_by: not implemented

# ---------------------------------------------------------------- CAD reconstruction
- name: BrepGaussian
  aliases: [BRepGaussian]
  category: cad_reconstruction
  venue: CVPR
  year: 2026
  venue_checked: true
  reference: "BRepGaussian: CAD Reconstruction from Multi-View Images with Gaussian Splatting, arXiv 2602.21105"
  summary: Two-stage 2DGS learning edge and patch features, then parametric fitting into a watertight B-rep.
  input: [images]
  output: [brep]
  speed_class: slow
  rendering_speed: not_applicable
  quality_class: medium_high
  rendering_quality: not_applicable
  difficulty: high
  code: unknown
  best_for: STEP models of mechanical parts directly from photos.
  strengths: [no point-cloud supervision, parametric faces and topology]
  weaknesses: [textureless, thin, specular and heavily occluded regions (seed), code not yet released]
  key_parameters: {}
  implemented_by: not implemented

- name: CSGNet
  aliases: []
  category: cad_reconstruction
  venue: CVPR
  year: 2018
  venue_checked: true
  reference: "Sharma et al., CSGNet: Neural Shape Parser for Constructive Solid Geometry (the seed lists CVPR'18 and NeurIPS'21 in two tables)"
  summary: A recurrent network parses a shape into a CSG program of primitives and boolean operations.
  input: [voxels, images]
  output: [csg]
  speed_class: fast
  rendering_speed: not_applicable
  quality_class: low
  rendering_quality: not_applicable
  difficulty: high
  code: open
  best_for: Program-like, editable descriptions of simple shapes.
  strengths: [compact editable output]
  weaknesses: [low resolution, limited primitive vocabulary, trained on synthetic shapes]
  key_parameters: {}
  implemented_by: not implemented

- name: BrepNet
  aliases: [BRepNet]
  category: cad_reconstruction
  venue: CVPR
  year: 2021
  venue_checked: false
  reference: "Lambourne et al., BRepNet: A topological message passing system for solid models (seed lists CVPR'22)"
  summary: Message passing over B-rep topology (coedges) for per-face segmentation of solid models.
  input: [brep]
  output: [labels]
  speed_class: fast
  rendering_speed: not_applicable
  quality_class: not_applicable
  rendering_quality: not_applicable
  difficulty: high
  code: open
  best_for: Labelling the faces of existing B-reps (machining features).
  strengths: [operates directly on B-rep topology]
  weaknesses: [needs a B-rep as input - does not reconstruct from point clouds despite the seed's table]
  key_parameters: {}
  implemented_by: not implemented

- name: DeepCAD
  aliases: []
  category: cad_reconstruction
  venue: ICCV
  year: 2021
  venue_checked: false
  reference: "Wu, Xiao & Zheng, DeepCAD: A Deep Generative Network for Computer-Aided Design Models (seed lists ICCV'21 and CVPR'21)"
  summary: Transformer autoencoder over sketch-and-extrude command sequences; point-cloud-to-CAD via a learned encoder.
  input: [points, cad_sequence]
  output: [cad_sequence, brep]
  speed_class: fast
  rendering_speed: not_applicable
  quality_class: low
  rendering_quality: not_applicable
  difficulty: high
  code: open
  best_for: Editable sketch-extrude histories of simple prismatic parts.
  strengths: [parametric, editable output]
  weaknesses: [sketch+extrude only, frequent invalid sequences, struggles with fillets/curved parts]
  key_parameters: {}
  implemented_by: not implemented

- name: RANSAC
  aliases: [Efficient RANSAC, Primitive fitting (RANSAC), Primitive fitting]
  category: cad_reconstruction
  venue: Computer Graphics Forum
  year: 2007
  venue_checked: true
  reference: "Schnabel, Wahl & Klein, Efficient RANSAC for Point-Cloud Shape Detection (CGF 2007); RANSAC: Fischler & Bolles, CACM 1981"
  summary: Detect planes, spheres, cylinders, cones and tori in an oriented point cloud by sampling minimal sets and scoring inliers.
  input: [points, mesh]
  output: [primitives]
  speed_class: fast
  processing_time: "0.2-0.8 s on 62.5 k points (CGAL, DESIGN)"
  rendering_speed: not_applicable
  quality_class: high
  rendering_quality: not_applicable
  difficulty: medium
  code: open
  best_for: Analytic faces for reverse-engineered STEP of mechanical parts.
  strengths: [analytic faces, robust to outliers, scale-aware thresholds]
  weaknesses: [noisy tori/cones flip between runs, needs good normals, over-segments free-form surfaces]
  key_parameters: {epsilon: "1 % of bbox diagonal", cluster_epsilon: "1 % of bbox diagonal", normal_threshold: "0.9", min_points: "1 %", probability: "0.05"}
  implemented_by: reverse.primitives

# ---------------------------------------------------------------- alternative primitives, semantics
- name: Semantic Foam
  aliases: []
  category: semantic_decomposition
  venue: CVPR (Highlight)
  year: 2026
  venue_checked: true
  reference: "Semantic Foam: Unifying Spatial and Semantic Scene Decomposition, arXiv 2604.26262"
  summary: Radiant Foam (Voronoi-cell radiance field) with a per-cell semantic feature field and spatial regularisation.
  input: [images]
  output: [voronoi_cells, labels]
  speed_class: slow
  rendering_speed: realtime
  quality_class: unknown
  rendering_quality: high
  difficulty: high
  code: none
  best_for: Object-level segmentation of reconstructed scenes (alternative to Gaussian Grouping/SAGA).
  strengths: [consistent segmentation across views, volumetric cells integrate with meshes]
  weaknesses: [no code (project page only), ray-traced Voronoi representation]
  key_parameters: {}
  implemented_by: not implemented

- name: DiffSoup
  aliases: []
  category: alternative_primitives
  venue: CVPR
  year: 2026
  venue_checked: true
  reference: "Tojo, Bickel & Umetani, DiffSoup: Direct Differentiable Rasterization of Triangle Soup for Extreme Radiance Field Simplification, arXiv 2603.27151"
  summary: A small soup of triangles with neural textures and binary opacity, trained by stochastic opacity masking.
  input: [images]
  output: [triangle_soup]
  speed_class: slow
  rendering_speed: realtime
  quality_class: low
  rendering_quality: medium_high
  difficulty: high
  code: open
  best_for: Radiance fields for laptops/phones and standard depth-tested pipelines.
  strengths: [15-20 k triangles (reported), standard z-buffer rendering]
  weaknesses: [unstructured soup - not a usable surface mesh]
  key_parameters: {}
  implemented_by: not implemented

- name: FTSplat
  aliases: []
  category: alternative_primitives
  venue: arXiv
  year: 2026
  venue_checked: true
  reference: "FTSplat: Feed-forward Triangle Splatting Network, arXiv 2603.05932"
  summary: Feed-forward network predicting pixel-aligned triangle surfaces from calibrated multi-view images.
  input: [images]
  output: [triangle_soup, mesh]
  speed_class: fast
  rendering_speed: realtime
  quality_class: medium
  rendering_quality: medium
  difficulty: high
  code: unknown
  best_for: Simulation-ready meshes for robotics simulators in one forward pass.
  strengths: [no per-scene optimisation, explicit triangles]
  weaknesses: [needs a trained network, feed-forward quality below per-scene fits]
  key_parameters: {}
  implemented_by: not implemented

- name: IRIS
  aliases: []
  category: alternative_primitives
  venue: arXiv
  year: 2026
  venue_checked: false
  reference: "arXiv 2603.15368 (per the seed; not confirmed)"
  summary: Gaussians as proxies for an implicit neural field, so edits on the proxies propagate to the INR (per the seed).
  input: [images]
  output: [3dgs, sdf]
  speed_class: unknown
  rendering_speed: unknown
  quality_class: unknown
  rendering_quality: unknown
  difficulty: unknown
  code: unknown
  best_for: Shape editing across Gaussian/implicit representations (per the seed).
  strengths: [editing transfers across representation boundaries]
  weaknesses: [details not verified here]
  key_parameters: {}
  implemented_by: not implemented

# ---------------------------------------------------------------- cross-domain
- name: RESPIRE
  aliases: []
  category: cross_domain
  venue: arXiv
  year: 2026
  venue_checked: false
  reference: "arXiv 2604.28179 (per the seed; not confirmed)"
  summary: CT-informed mesh-anchored Gaussians for dynamic bronchoscopy (per the seed).
  input: [video, mesh]
  output: [3dgs]
  speed_class: unknown
  rendering_speed: realtime
  quality_class: unknown
  rendering_quality: unknown
  difficulty: high
  code: unknown
  best_for: Medical endoscopy with a CT-derived mesh prior.
  strengths: [topology from a prior mesh]
  weaknesses: [domain-specific, details not verified here]
  key_parameters: {}
  implemented_by: not implemented

- name: RGS
  aliases: []
  category: cross_domain
  venue: arXiv
  year: 2026
  venue_checked: false
  reference: "arXiv 2604.27552 (per the seed; not confirmed)"
  summary: Residual wavelet Gaussians - geometric base plus residual detail Gaussians for sparse-view CBCT (per the seed).
  input: [measurements]
  output: [volume]
  speed_class: unknown
  rendering_speed: not_applicable
  quality_class: unknown
  rendering_quality: not_applicable
  difficulty: high
  code: unknown
  best_for: Sparse-view cone-beam CT.
  strengths: [spectral base/detail split]
  weaknesses: [domain-specific, details not verified here]
  key_parameters: {}
  implemented_by: not implemented

- name: GS-DOT
  aliases: []
  category: cross_domain
  venue: arXiv
  year: 2026
  venue_checked: true
  reference: "Jiang, GS-DOT: Gaussian splatting-based image reconstruction for diffuse optical tomography, arXiv 2604.23675"
  summary: Absorption coefficients as a sparse sum of anisotropic Gaussians fitted under photon diffusion transport.
  input: [measurements]
  output: [volume]
  speed_class: unknown
  rendering_speed: not_applicable
  quality_class: not_applicable
  rendering_quality: not_applicable
  difficulty: high
  code: unknown
  best_for: Diffuse optical tomography with low memory.
  strengths: [huge memory reduction vs voxels (reported), noise robust]
  weaknesses: [validated on synthetic tissue only]
  key_parameters: {}
  implemented_by: not implemented

- name: BiSplat-WRF
  aliases: []
  category: cross_domain
  venue: IEEE ICC Workshop
  year: 2026
  venue_checked: false
  reference: "per the seed; no public page found"
  summary: Planar 2D Gaussians with a bilinear spatial transformer for wireless radiance fields (per the seed).
  input: [measurements]
  output: [volume]
  speed_class: unknown
  rendering_speed: unknown
  quality_class: not_applicable
  rendering_quality: unknown
  difficulty: unknown
  code: unknown
  best_for: Wireless (RF) field prediction.
  strengths: [adapts splatting to the angular domain (per the seed)]
  weaknesses: [domain-specific, not verified here]
  key_parameters: {}
  implemented_by: not implemented

- name: D-Rex
  aliases: [DRex]
  category: cross_domain
  venue: arXiv
  year: 2026
  venue_checked: false
  reference: "Teufel et al., D-Rex: Diffusion Rendering for Relightable Expressive Avatars, arXiv 2604.27871 (the seed says SIGGRAPH'26; not confirmed)"
  summary: Relighting as an image-space post-process - a LoRA-tuned video diffusion model maps flat-lit avatar renders to target illumination.
  input: [images, video]
  output: [relit_images]
  speed_class: slow
  rendering_speed: slow
  quality_class: not_applicable
  rendering_quality: high
  difficulty: high
  code: unknown
  best_for: Relighting any white-light avatar system.
  strengths: [decoupled from the avatar model, temporally consistent]
  weaknesses: [person-specific light-stage data, diffusion inference cost]
  key_parameters: {}
  implemented_by: not implemented

- name: Fake3DGS
  aliases: []
  category: benchmark
  venue: ICPR (accepted, per arXiv comments)
  year: 2026
  venue_checked: true
  reference: "Di Nucci et al., Fake3DGS: A Benchmark for 3D Manipulation Detection in Neural Rendering, arXiv 2604.27590"
  summary: Benchmark of edited 3DGS scenes plus a 3D-aware detector working on Gaussian attributes.
  input: [3dgs, images]
  output: [labels]
  speed_class: fast
  rendering_speed: not_applicable
  quality_class: not_applicable
  rendering_quality: not_applicable
  difficulty: medium
  code: open
  best_for: Checking whether a 3DGS scene was manipulated.
  strengths: [41 k scenes, cross-editor evaluation]
  weaknesses: [detection only, two editing pipelines]
  key_parameters: {}
  implemented_by: not implemented
