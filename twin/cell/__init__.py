"""The cell's MJCF: composition, loading, and the element names the code uses."""

from twin.cell import names
from twin.cell.compose import CELL_XML, POOL_SIZE, cell_xml_text, compose_cell
from twin.cell.load import load_cell_model

__all__ = ["names", "CELL_XML", "POOL_SIZE", "cell_xml_text", "compose_cell", "load_cell_model"]
