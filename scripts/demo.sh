#!/usr/bin/env bash
# The main job: make a sample of raw SICK-style frames, turn them into a 3D survey with eq. 7,
# inspect and filter it; simulate a labelled 1 km catenary survey and segment it with the shipped
# model, printing the accuracy against the simulator's truth. Outputs go to demo_out/.
set -euo pipefail
cd "$(dirname "$0")/.."
LI=.venv/bin/lidarinspect
mkdir -p demo_out
.venv/bin/python scripts/make_sample_frames.py demo_out/sample.frames.npz --metres 200
$LI convert demo_out/sample.frames.npz demo_out/sample.laz
$LI info demo_out/sample.laz
$LI filter demo_out/sample.laz demo_out/wires.ply --passthrough y:4:7 --sor 16:2.0 --voxel 0.02
$LI info demo_out/wires.ply
# a simulated, labelled 1 km catenary survey (SICK LMS511 model), its summary and a picture
$LI simulate catenary --km 1 --seed 7 -o demo_out/cat --png --overwrite
$LI info demo_out/cat/catenary-s7.las
# segment it with the shipped robotnet-catenary model: per-class summary, accuracy against the
# simulator's truth, the labelled survey (LAZ) and its JSON summary
$LI segment demo_out/cat/catenary-s7.las -o demo_out/catenary-s7.labelled.laz --no-progress
$LI models --pretrained
echo "picture: demo_out/cat/catenary-s7.png; labelled survey: demo_out/catenary-s7.labelled.laz"
