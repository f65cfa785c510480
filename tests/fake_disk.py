"""A log file that fails with ENOSPC once ``limit`` bytes are written: a disk filling up mid-run."""

import errno


class FullDisk:
    def __init__(self, path, limit):
        self.f = open(path, "wb")
        self.limit = limit
        self.n = 0

    def write(self, b):
        if self.n + len(b) > self.limit:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.n += len(b)
        return self.f.write(b)

    def tell(self):
        return self.f.tell()

    def flush(self):
        self.f.flush()

    def close(self):
        self.f.close()
