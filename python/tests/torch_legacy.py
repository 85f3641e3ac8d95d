"""Reads a legacy (non-zip) torch file into numpy arrays without torch."""
import pickle, struct, sys
import numpy as np

DTYPES = {"FloatStorage": np.float32, "DoubleStorage": np.float64, "LongStorage": np.int64,
          "IntStorage": np.int32, "HalfStorage": np.float16, "ByteStorage": np.uint8}

class _Storage:
    def __init__(self, dtype): self.dtype = dtype

class _Unpickler(pickle.Unpickler):
    def __init__(self, f, storages):
        super().__init__(f)
        self.storages = storages
    def find_class(self, module, name):
        if module == "torch" and name in DTYPES:
            return _Storage(DTYPES[name])
        if module == "torch._utils" and name == "_rebuild_tensor_v2":
            return lambda storage, offset, size, stride, *rest: ("tensor", storage, offset, size, stride)
        if module == "collections" and name == "OrderedDict":
            import collections; return collections.OrderedDict
        raise pickle.UnpicklingError(f"unexpected global {module}.{name}")
    def persistent_load(self, pid):
        kind, storage_type, key, location, numel = pid[:5]
        self.storages.setdefault(key, storage_type.dtype)
        return key

def load(path):
    with open(path, "rb") as f:
        for _ in range(3):
            pickle.load(f)  # magic, protocol, sys info
        storages = {}
        obj = _Unpickler(f, storages).load()
        keys = pickle.load(f)
        data = {}
        for key in keys:
            (numel,) = struct.unpack("<q", f.read(8))
            dtype = storages[key]
            data[key] = np.frombuffer(f.read(numel * np.dtype(dtype).itemsize), dtype=dtype)
    out = {}
    for name, (_, key, offset, size, stride) in obj.items():
        flat = data[key]
        itemsize = flat.dtype.itemsize
        out[name] = np.lib.stride_tricks.as_strided(flat[offset:], shape=size,
                                                    strides=[s * itemsize for s in stride]).copy()
    return out

if __name__ == "__main__":
    for k, v in load(sys.argv[1]).items():
        print(k, v.shape, v.dtype)
