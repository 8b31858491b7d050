#!/usr/bin/env bash
# Render the gallery (docs/scene-formats.md): 256-pixel-wide PNG previews of the shared glTF scenes and of the
# bundled Cornell boxes, and of the feature scenes that scenes/features/make_features.py writes. Run from the repository root: bash docs/make_gallery.sh
# (scenes without lights get a grey constant environment so that they are visible).
set -euo pipefail
shared=${SHARED_SCENES:-../shared/scenes}
out=docs/gallery
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$out"
render() {  # name scene [options...]
  local name=$1 scene=$2
  shift 2
  pathtracer render "$scene" -o "$tmp/$name.exr" --preview "$out/$name.png" --width 256 -q "$@"
  echo "$out/$name.png"
}
cornell=(--look-from -278,273,800 --look-at -278,273,0 --fov 39.3)  # the original camera: the OBJ files have none
render cornell-box scenes/cornell-box/cornell-box.obj --spp 256 "${cornell[@]}"
render cornell-spheres scenes/cornell-spheres/cornell-spheres.obj --spp 256 "${cornell[@]}"
render cornell-box-gltf scenes/cornell-box/cornell-box.gltf --spp 256
render emissive-strength "$shared/EmissiveStrengthTest/EmissiveStrengthTest.glb" --spp 64 --background 0.05,0.05,0.05
render lights-punctual-lamp "$shared/LightsPunctualLamp/glTF/LightsPunctualLamp.gltf" --spp 64 --background 0.2,0.2,0.2
render metal-rough-spheres "$shared/MetalRoughSpheresNoTextures/MetalRoughSpheresNoTextures.glb" --spp 64 --background 0.8,0.8,0.8
render transmission "$shared/TransmissionTest/TransmissionTest.glb" --spp 64
render transmission-roughness "$shared/TransmissionRoughnessTest/TransmissionRoughnessTest.glb" --spp 64 --background 0.8,0.8,0.8
render box-textured "$shared/BoxTextured/BoxTextured.glb" --spp 32 --background 0.8,0.8,0.8 --look-from 1.2,1.0,1.6 --look-at 0,0,0
render specular "$shared/SpecularTest/SpecularTest.glb" --spp 64 --background 0.8,0.8,0.8
render attenuation "$shared/AttenuationTest/AttenuationTest.glb" --spp 64 --background 0.8,0.8,0.8
# the feature scenes (clearcoat, sheen, anisotropy, vertex colours, absorbing glass; bump map,
# cut-outs, MTL PBR with clearcoat), written by scenes/features/make_features.py
python scenes/features/make_features.py "$tmp/features" > /dev/null
render materials "$tmp/features/materials.glb" --spp 256 --width 512 --background 0.02,0.02,0.02
render maps "$tmp/features/maps.obj" --spp 256 --look-from 0,1.5,5 --look-at 0,1.2,0 --fov 40
