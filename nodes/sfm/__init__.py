"""Structure from motion: cameras and sparse points estimated from photos with pycolmap."""
