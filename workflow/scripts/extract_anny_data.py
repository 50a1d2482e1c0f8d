"""Extract the ``anny/data/`` folder of the anny wheel into DEST/data (no code, no torch)."""

import shutil
import sys
import zipfile
from pathlib import Path

wheel, dest = Path(sys.argv[1]), Path(sys.argv[2])
tmp = dest.with_name(dest.name + ".partial")
shutil.rmtree(tmp, ignore_errors=True)
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        if name.startswith("anny/data/") and not name.endswith("/"):
            out = tmp / name[len("anny/") :]
            out.parent.mkdir(parents=True, exist_ok=True)
            with z.open(name) as src, open(out, "wb") as dst:
                shutil.copyfileobj(src, dst)
shutil.rmtree(dest, ignore_errors=True)
tmp.rename(dest)
print(f"extracted {sum(1 for _ in dest.rglob('*') if _.is_file())} files into {dest}")
