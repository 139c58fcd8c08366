"""Crafted pickles for the security tests: loading one writes a file, the stand-in for any code."""

import base64
import json
import pickle
import zipfile
from pathlib import Path


class WritesAFile:
    """Unpickling this writes its path."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (Path.write_text, (Path(self.path), "pwned"))


def poison_zip(model_zip: Path, marker: Path) -> None:
    """Replace a cloudpickled field of an SB3 zip's ``data`` by a payload that writes ``marker``."""
    with zipfile.ZipFile(model_zip) as z:
        files = {name: z.read(name) for name in z.namelist()}
    data = json.loads(files["data"])
    data["lr_schedule"][":serialized:"] = base64.b64encode(pickle.dumps(WritesAFile(marker))).decode()
    files["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(model_zip, "w") as z:
        for name, content in files.items():
            z.writestr(name, content)
