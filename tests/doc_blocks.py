"""The Python examples of a Markdown file, for the tests that run them as a user would."""

import re
from pathlib import Path


def python_blocks(path: Path) -> list[str]:
    """The bodies of the file's ```python blocks, in order."""
    return re.findall(r"^```python\n(.*?)^```", path.read_text(), flags=re.S | re.M)
