"""Collective operations on flat NumPy arrays, over MPI (mpi4py) or within one process.

Everything that crosses ranks goes through :class:`Communicator`: reductions of small
arrays and all-to-all exchanges of rows of one contiguous array (buffer protocol, no
pickled Python objects).  :class:`SerialCommunicator` has the same interface for one
process, so the distributed code runs, and is tested, without MPI installed.

Every method is collective: all ranks call it in the same order.
"""

from __future__ import annotations

import numpy as np

_OPS = ("sum", "min", "max")


def _row_bytes(values: np.ndarray) -> int:
    return int(values.dtype.itemsize * int(np.prod(values.shape[1:], dtype=np.int64)))


def _as_bytes(values: np.ndarray) -> np.ndarray:
    values = np.ascontiguousarray(values)
    return values.reshape(-1).view(np.uint8)


def _check_op(op: str) -> None:
    if op not in _OPS:
        raise ValueError(f"reduction must be one of {_OPS}, got {op!r}")


class SerialCommunicator:
    """The one-rank communicator: every collective is the identity.

    Counters (for the cost model of docs/parallel.md; never printed): ``bytes_sent`` and
    ``bytes_received``, the payload of :meth:`alltoallv` and :meth:`allgatherv` to and from other
    ranks; ``calls``, the number of collective calls by name (each one at least one network
    latency on R > 1 ranks).  They stay zero on one rank."""

    size = 1
    rank = 0

    def __init__(self):
        self.bytes_sent = 0
        self.bytes_received = 0
        self.calls = dict.fromkeys(("allreduce", "alltoall", "alltoallv", "allgatherv", "barrier"), 0)

    def counters(self) -> dict[str, int]:
        """A copy of the counters: bytes sent and received, and collective calls by name."""
        return {"bytes_sent": self.bytes_sent, "bytes_received": self.bytes_received, **self.calls}

    def allreduce(self, values, op: str = "sum") -> np.ndarray:
        _check_op(op)
        return np.array(values, copy=True)

    def alltoall(self, counts: np.ndarray) -> np.ndarray:
        return np.array(counts, dtype=np.int64, copy=True)

    def alltoallv(self, values: np.ndarray, send_counts: np.ndarray) -> np.ndarray:
        if int(np.sum(send_counts)) != len(values):
            raise ValueError(f"send counts {list(send_counts)} do not add up to the {len(values)} rows given")
        return np.array(values, copy=True)

    def allgatherv(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.array(values, copy=True), np.array([len(values)], dtype=np.int64)

    def barrier(self) -> None:
        return None

    def abort(self, code: int = 1) -> None:
        raise SystemExit(code)


class Communicator(SerialCommunicator):
    """An mpi4py communicator (default ``MPI.COMM_WORLD``) behind the same small interface.

    ``bytes_sent`` counts the payload this rank sent to other ranks in :meth:`alltoallv`
    and :meth:`allgatherv` (reductions of a few numbers are not counted)."""

    def __init__(self, mpi_comm=None):
        super().__init__()
        from mpi4py import MPI

        self._mpi = MPI
        self._comm = MPI.COMM_WORLD if mpi_comm is None else mpi_comm
        self.size = self._comm.Get_size()
        self.rank = self._comm.Get_rank()

    def allreduce(self, values, op: str = "sum") -> np.ndarray:
        """Element-wise ``op`` ("sum", "min", "max") over ranks of a small array or scalar."""
        _check_op(op)
        send = np.ascontiguousarray(np.asarray(values))
        recv = np.empty_like(send)
        mpi_op = {"sum": self._mpi.SUM, "min": self._mpi.MIN, "max": self._mpi.MAX}[op]
        self._comm.Allreduce(send, recv, op=mpi_op)
        self.calls["allreduce"] += 1
        return recv

    def alltoall(self, counts: np.ndarray) -> np.ndarray:
        """One int64 per destination rank in, one per source rank out."""
        send = np.ascontiguousarray(counts, dtype=np.int64)
        if send.shape != (self.size,):
            raise ValueError(f"alltoall needs one count per rank ({self.size}), got shape {send.shape}")
        recv = np.empty(self.size, dtype=np.int64)
        self._comm.Alltoall(send, recv)
        self.calls["alltoall"] += 1
        return recv

    def alltoallv(self, values: np.ndarray, send_counts: np.ndarray) -> np.ndarray:
        """Rows of ``values`` grouped by destination (``send_counts[r]`` rows for rank r, in rank
        order) go to their ranks; returns the rows received, grouped by source rank."""
        values = np.ascontiguousarray(values)
        send_counts = np.asarray(send_counts, dtype=np.int64)
        if int(send_counts.sum()) != len(values):
            raise ValueError(f"send counts {list(send_counts)} do not add up to the {len(values)} rows given")
        recv_counts = self.alltoall(send_counts)
        row = _row_bytes(values)
        recv = np.empty((int(recv_counts.sum()), *values.shape[1:]), dtype=values.dtype)
        sb = send_counts * row
        rb = recv_counts * row
        sd = np.concatenate([[0], np.cumsum(sb)[:-1]])
        rd = np.concatenate([[0], np.cumsum(rb)[:-1]])
        if max(int(sb.sum()), int(rb.sum())) >= 2**31:
            raise OverflowError("an exchange of 2 GiB or more per rank is not supported yet; use more ranks")
        byte = self._mpi.BYTE
        self._comm.Alltoallv([_as_bytes(values), (sb.astype(np.int32), sd.astype(np.int32)), byte],
                             [_as_bytes(recv), (rb.astype(np.int32), rd.astype(np.int32)), byte])
        self.bytes_sent += int(sb.sum() - sb[self.rank])
        self.bytes_received += int(rb.sum() - rb[self.rank])
        self.calls["alltoallv"] += 1
        return recv

    def allgatherv(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every rank's rows, concatenated in rank order, and the row count of each rank."""
        values = np.ascontiguousarray(values)
        counts = np.empty(self.size, dtype=np.int64)
        self._comm.Allgather(np.array([len(values)], dtype=np.int64), counts)
        row = _row_bytes(values)
        recv = np.empty((int(counts.sum()), *values.shape[1:]), dtype=values.dtype)
        rb = counts * row
        rd = np.concatenate([[0], np.cumsum(rb)[:-1]])
        self._comm.Allgatherv([_as_bytes(values), self._mpi.BYTE],
                              [_as_bytes(recv), (rb.astype(np.int32), rd.astype(np.int32)), self._mpi.BYTE])
        self.bytes_sent += int(len(values) * row * (self.size - 1))
        self.bytes_received += int(rb.sum() - rb[self.rank])
        self.calls["allgatherv"] += 1
        return recv, counts

    def barrier(self) -> None:
        self._comm.Barrier()
        self.calls["barrier"] += 1

    def abort(self, code: int = 1) -> None:
        """Stop every rank (a failing rank calls this so that the others never hang)."""
        self._comm.Abort(code)


def mpi_available() -> bool:
    """True when mpi4py imports (the ``[mpi]`` extra is installed)."""
    try:
        import mpi4py  # noqa: F401
    except ImportError:
        return False
    return True


def world() -> SerialCommunicator:
    """The communicator of all processes: MPI's world when mpi4py is installed, else one rank."""
    return Communicator() if mpi_available() else SerialCommunicator()
