"""Height-map input/output: readers, levelling (plane, median of rows) and atomic writers.

Heights and lateral sizes are in metres throughout; row 0 is the top of the image.
"""

from .level import align_rows_median, level, level_plane
from .writers import write_gsf, write_gwy, write_image, write_npy, write_png
from .read import read_specimen
from .specimen import Specimen, save_specimen, specimen_from_array

__all__ = ["level_plane", "align_rows_median", "level", "write_npy", "write_png", "write_gwy",
           "write_gsf", "write_image", "Specimen", "read_specimen", "save_specimen",
           "specimen_from_array"]
