"""Data: file formats, benchmark datasets, the synthetic scene generators, augmentation.

Every dataset yields the sample dicts described in :mod:`edgestereo.data.base`.
"""
from .augment import AugmentedDataset, StereoAugment
from .base import FileStereoDataset, StereoRecord
from .edges import EdgeDataset, EdgeMix, EdgeVariants, MulticueEdges, PascalContextEdges
from .layered import LayeredStereo, make_layered_scene
from .kitti import KITTI2012_VAL_INDICES, KITTIStereo
from .middlebury import Middlebury, read_middlebury_disparity
from .pfm import read_pfm, write_pfm
from .png import (
    read_cityscapes_disparity,
    read_edge_map,
    read_image,
    read_kitti_disparity,
    write_cityscapes_disparity,
    write_edge_map,
    write_image,
    write_kitti_disparity,
)
from .resize import resize_disparity
from .sceneflow import FlyingThings3D, read_sceneflow_disparity
from .synthetic import SyntheticEdges, SyntheticStereo, make_scene

__all__ = [
    "AugmentedDataset",
    "StereoAugment",
    "FileStereoDataset",
    "StereoRecord",
    "EdgeDataset",
    "EdgeMix",
    "EdgeVariants",
    "MulticueEdges",
    "PascalContextEdges",
    "KITTI2012_VAL_INDICES",
    "KITTIStereo",
    "LayeredStereo",
    "make_layered_scene",
    "Middlebury",
    "read_middlebury_disparity",
    "read_pfm",
    "write_pfm",
    "read_cityscapes_disparity",
    "read_edge_map",
    "read_image",
    "read_kitti_disparity",
    "write_cityscapes_disparity",
    "write_edge_map",
    "write_image",
    "write_kitti_disparity",
    "resize_disparity",
    "FlyingThings3D",
    "read_sceneflow_disparity",
    "SyntheticEdges",
    "SyntheticStereo",
    "make_scene",
]
