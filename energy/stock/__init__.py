"""The stock being cut: a height field of the part, the tools that cut it, the material's
specific cutting energy — per move, the volume removed and whether a feed move cut air.

It reads canonical motion (``gcode``) and never feeds back into ``gcode`` or ``planner``; the audit
(``energy.pipeline``) joins its per-move figures to the accounts by motion index.
"""

from energy.stock.materials import MATERIALS, Material, material
from energy.stock.removal import (DEFAULT_AIR_MARGIN_MM, DEFAULT_RESOLUTION_MM, StockBox,
                                  StockResult, auto_box, parse_stock, stock_pass)
from energy.stock.tools import CuttingTool, ToolComment, ToolResolver, parse_tool_comment, tool_comments
from energy.stock.zmap import HeightField

__all__ = ["MATERIALS", "Material", "material", "DEFAULT_AIR_MARGIN_MM", "DEFAULT_RESOLUTION_MM",
           "StockBox", "StockResult", "auto_box", "parse_stock", "stock_pass", "CuttingTool",
           "ToolComment", "ToolResolver", "parse_tool_comment", "tool_comments", "HeightField"]
