"""The paper's offline augmentations, applied to an image and its segmentation together so that the
boxes of the augmented image are re-derived from where the parts' pixels went.

Horizontal and vertical flips, rotation within +-15 degrees, shear within +-10 degrees, brightness
within +-20 %, blur up to 1 px, salt-and-pepper noise on up to 0.97 % of the pixels."""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from egrap.perception.letterbox import PAD_VALUE


@dataclass(frozen=True, slots=True)
class Augmentation:
    rotation_deg: float = 15.0
    shear_deg: float = 10.0
    brightness: float = 0.20
    blur_px: float = 1.0
    noise_fraction: float = 0.0097


def augment(image: np.ndarray, segmentation: np.ndarray, rng: np.random.Generator,
            spec: Augmentation = Augmentation()) -> tuple[np.ndarray, np.ndarray]:
    """One random draw of every augmentation on a square canvas and its body-id map."""
    size = image.shape[0]
    if rng.random() < 0.5:
        image, segmentation = image[:, ::-1], segmentation[:, ::-1]
    if rng.random() < 0.5:
        image, segmentation = image[::-1], segmentation[::-1]
    angle = rng.uniform(-spec.rotation_deg, spec.rotation_deg)
    shear = math.tan(math.radians(rng.uniform(-spec.shear_deg, spec.shear_deg)))
    centre = (size - 1) / 2
    rotation = np.vstack([cv2.getRotationMatrix2D((centre, centre), angle, 1.0), [0, 0, 1]])
    shearing = np.array([[1, shear, -shear * centre], [0, 1, 0], [0, 0, 1]])
    affine = (shearing @ rotation)[:2]
    image = cv2.warpAffine(np.ascontiguousarray(image), affine, (size, size), flags=cv2.INTER_LINEAR,
                           borderValue=(PAD_VALUE, PAD_VALUE, PAD_VALUE))
    segmentation = cv2.warpAffine(np.ascontiguousarray(segmentation).astype(np.float32), affine, (size, size),
                                  flags=cv2.INTER_NEAREST, borderValue=-1).astype(np.int32)
    out: np.ndarray = image.astype(np.float32) * rng.uniform(1 - spec.brightness, 1 + spec.brightness)
    sigma = rng.uniform(0, spec.blur_px)
    if sigma > 0.05:
        out = cv2.GaussianBlur(out, (3, 3), sigma)
    noisy = rng.random(out.shape[:2]) < rng.uniform(0, spec.noise_fraction)
    out[noisy] = rng.choice([0.0, 255.0], size=(int(noisy.sum()), 1))
    return np.clip(out, 0, 255).astype(np.uint8), segmentation
