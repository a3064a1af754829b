"""Reading run packs (`scl sweep --pack`): a sweep directory's result files in one HDF5 file.

A pack `<config>-pack.h5` holds each run's result file zlib-compressed, back to back in the byte
dataset `images`, with an index sorted by seed (`seed`, `offset`, `size`, `image_size`, and
`sha256` of the stored bytes). `Pack(path).run(seed)` is the `Run` of that seed, read from the
very bytes `scl sweep` wrote before packing them (`scl unpack` writes them back as a file)."""

import hashlib
import io
import os
import zlib

import numpy as np


def is_pack(path):
    """True if `path` is an HDF5 file with the root attribute `scl_pack`."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return "scl_pack" in f.attrs
    except (OSError, ValueError):
        return False


def split_seed(path):
    """'dir/x-pack.h5#7' -> ('dir/x-pack.h5', 7); a path without '#N' -> (path, None)."""
    head, sep, tail = str(path).rpartition("#")
    if sep and tail.isdigit() and not os.path.exists(str(path)):
        return head, int(tail)
    return str(path), None


class Pack:
    """A run pack opened for reading: `seeds`, `config_name`, `image(seed)`, `run(seed)`."""

    def __init__(self, path):
        import h5py

        self.path = str(path)
        with h5py.File(self.path, "r") as f:
            if "scl_pack" not in f.attrs:
                raise ValueError("%s: not an scl run pack (no scl_pack attribute)" % self.path)
            if int(f.attrs["scl_pack"]) != 1:
                raise ValueError("%s: run pack format %s; this reader knows 1" % (self.path, f.attrs["scl_pack"]))
            name = f.attrs.get("config_name", b"")
            self.config_name = name.decode() if isinstance(name, bytes) else str(name)
            self.seeds = np.asarray(f["seed"][...], dtype=np.uint64)
            self._offset = np.asarray(f["offset"][...], dtype=np.uint64)
            self._size = np.asarray(f["size"][...], dtype=np.uint64)
            self._image_size = np.asarray(f["image_size"][...], dtype=np.uint64)
            self._sha = [s.decode() if isinstance(s, bytes) else str(s) for s in f["sha256"][...]]
        self._where = {int(s): i for i, s in enumerate(self.seeds)}

    def __contains__(self, seed):
        return int(seed) in self._where

    def __len__(self):
        return len(self.seeds)

    def image(self, seed):
        """The result file of `seed` as bytes, checked against the index (sha256, size)."""
        import h5py

        i = self._where.get(int(seed))
        if i is None:
            raise KeyError("%s: no run of seed %s" % (self.path, seed))
        start, size = int(self._offset[i]), int(self._size[i])
        with h5py.File(self.path, "r") as f:
            stored = f["images"][start:start + size].tobytes()
        return self._unpacked(i, stored)

    def _unpacked(self, i, stored):
        """Entry i's stored bytes checked against the index (sha256) and decompressed (size)."""
        seed = int(self.seeds[i])
        if hashlib.sha256(stored).hexdigest() != self._sha[i]:
            raise ValueError("%s: seed %d: sha256 mismatch: the packed run's bytes were modified"
                             % (self.path, seed))
        image = zlib.decompress(stored)
        if len(image) != int(self._image_size[i]):
            raise ValueError("%s: seed %d: %d bytes decompressed, the index says %d"
                             % (self.path, seed, len(image), int(self._image_size[i])))
        return image

    def images(self):
        """(seed, result file bytes) of every run, in seed order, checked as image() checks;
        `images` is read once."""
        import h5py

        with h5py.File(self.path, "r") as f:
            data = f["images"][...].tobytes()
        for i, seed in enumerate(self.seeds):
            start, size = int(self._offset[i]), int(self._size[i])
            yield int(seed), self._unpacked(i, data[start:start + size])

    def open(self, seed):
        """An h5py.File (read-only) of the run of `seed`, in memory."""
        import h5py

        return h5py.File(io.BytesIO(self.image(seed)), "r")

    def run(self, seed):
        """The Run of `seed` (as load_run of its file)."""
        from .run import Run

        return Run("%s#%d" % (self.path, int(seed)), file=io.BytesIO(self.image(seed)))

    def __repr__(self):
        return "Pack(%r: %s, %d runs)" % (self.path, self.config_name, len(self.seeds))


def open_pack(path):
    """Opens a run pack; see Pack."""
    return Pack(path)
