"""RobotNet's whole inference forward with the glue between its matrix products fused (Numba).

Eager RobotNet runs ~28 dense matrix products and, around them, some 300 small PyTorch kernels
(gathers, pads, concatenations, biases, ReLUs, poolings, sigmoids, per-rank sums), each a pass over
a (points, channels) table plus a dispatch. At 1 × 1000 points the products are a fraction of the
time (``benchmarks/robotnet_bound.py``). :class:`FusedRobotNet` keeps every matrix product in
PyTorch (the same ``F.linear`` calls on the same operands as eager) and runs what lies between
two of them as one Numba loop nest: a block's neighbour table and aggregation with the
concatenation, a DP module's depthwise window with its bias and ReLU, a dense window's
gather-sum with its bias and ReLU, a whole attention module (C_attention's pooling per sample,
its two-layer MLP and sigmoid, S_attention's channel pooling, kernel-7 window and sigmoid, both
products), the global max with the jump connections.

Same function and weights: the per-element arithmetic is eager's in eager's order, except the
sums inside the tiny attention products, the channel mean and the sigmoids' ``exp`` (last-bit
differences; the tests hold 99.9 % of the log-probabilities within 1e-4 of eager PyTorch's, the
parity rule of every backend, and all within 1e-3: a log-probability of −500 has float32 steps
of 6e-5). Inference only (no autograd), float32, CPU, one row of samples laid end to end
(:mod:`.segments`), which is how every backend runs RobotNet
(:func:`.segments.forward_distinct`). The weights are read when the network is built and again
whenever a parameter changes. The row-wise kernels run as Numba parallel loops over torch's
thread count from 2 × ``PARALLEL_ROWS`` rows (:mod:`._threads`).

Shapes: points (1, M, C_in), idx (1, M, k), ``segments`` of S samples → (1, M, classes) log-probs.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from ..core.errors import MissingDependency, ParameterError
from ._threads import jit_pair, parallel_parts, run
from .segments import Segments

__all__ = ["FusedRobotNet"]

_JIT: dict[str, Any] = {}
#: rows per thread below which a row-wise kernel runs in one part (a parallel region costs a few µs)
PARALLEL_ROWS = 256
#: rows of whole samples the network runs at a time: a row of 16 × 1 000 points took 97.36 ms in
#: one go and 77.52 ms in runs of 4 samples (its 8–20 MB tables leave the caches; a `/tmp` script,
#: the two settings alternating)
CHUNK_ROWS = 4096


def _kernels() -> dict[str, Any]:
    """The compiled kernels; a row-wise one as a (serial, parallel) pair (:mod:`._threads`)."""
    if not _JIT:
        try:
            import numba
        except ImportError:
            raise MissingDependency("numba", "fast", "kernels='fused' (fused CPU network)") from None
        global prange, fma
        prange = numba.prange  # read when the kernels compile: the parallel forms split their rows
        fma = _fma_intrinsic()
        # "contract" where eager computes a fused multiply-add (addcmul, the depthwise taps);
        # plain IEEE arithmetic where it multiplies and adds in separate kernels
        contract = {"fastmath": {"contract"}}
        _JIT["table"] = jit_pair(_table)
        _JIT["aggregate"] = jit_pair(_aggregate, **contract)
        _JIT["depthwise"] = jit_pair(_depthwise, **contract)
        _JIT["window_sum"] = jit_pair(_window_sum)
        plain = numba.njit(cache=True, boundscheck=False, nogil=True)
        _JIT["attention"] = jit_pair(_attention)
        _JIT["head"] = plain(_head)
    return _JIT


#: ``numba.prange`` once the kernels compile (plain ``range`` for the Python forms)
prange = range


def _fma_python(a: float, b: float, c: float) -> float:
    """a · b + c (the Python form; compiled, one rounding: :func:`_fma_intrinsic`)."""
    return a * b + c


#: ``fma(a, b, c)`` in the kernels: :func:`_fma_intrinsic` once they compile
fma = _fma_python


def _fma_intrinsic() -> Any:
    """float32 ``fma(a, b, c)`` = a · b + c rounded once (LLVM's ``llvm.fma``): the multiply-add
    order of oneDNN / MKL's products written out, so their results come out bit for bit
    (``fastmath`` contraction fuses whichever product LLVM picks)."""
    from numba import types
    from numba.extending import intrinsic

    @intrinsic
    def fma32(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return builder.fma(*args)

        return types.float32(types.float32, types.float32, types.float32), codegen

    return fma32


def _table(xyz: np.ndarray, moved_t: np.ndarray, fpart: np.ndarray, moved: np.ndarray, table: np.ndarray,
           lo: int, hi: int, parts: int) -> None:  # pragma: no cover - compiled
    """Rows lo … hi of a block's ``moved = xyz · moved_t`` ([W_Δ·x; W_d·x], a product of depth 3
    here rather than a call of MKL's GEMM, whose sum it repeats: x0·w0, then two fused
    multiply-adds, bit for bit, tested) and neighbour side ``table = moved + [fpart; 0]``.
    Shapes: xyz (M, 3), moved_t (3, 2W), fpart (M, W) → moved, table (M, 2W)."""
    width = fpart.shape[1]
    zero = np.float32(0.0)
    w0, w1, w2 = moved_t[0], moved_t[1], moved_t[2]
    for part in prange(parts):  # part … of the rows lo … hi, on a thread of its own
        first = lo + (hi - lo) * part // parts
        last = lo + (hi - lo) * (part + 1) // parts
        for r in range(first, last):
            t, m, f = table[r], moved[r], fpart[r]
            x0, x1, x2 = xyz[r, 0], xyz[r, 1], xyz[r, 2]
            for c in range(2 * width):
                m[c] = fma(x2, w2[c], fma(x1, w1[c], x0 * w0[c]))
            for c in range(width):
                t[c] = m[c] + f[c]
                t[width + c] = m[width + c] + zero


def _aggregate(moved: np.ndarray, table: np.ndarray, bias_d: np.ndarray, idx: np.ndarray, feats: np.ndarray,
               out: np.ndarray, lo: int, hi: int, parts: int) -> None:  # pragma: no cover - compiled
    """Rows lo … hi of ``out = [Σ_j ReLU(n_j − c_i)[:W] · ReLU(n_j − c_i)[W:]; feats]``
    (Block.aggregate), the neighbour side n = ``table`` (:func:`_table`), the centre side
    c = moved − [0; b_d]. Rows are taken as 1-D views (``table[r]``): the index of a row read
    from ``idx`` is then checked once, not per channel, and the channel loops vectorise."""
    k = idx.shape[1]
    width = table.shape[1] // 2
    cin = feats.shape[1]
    zero = np.float32(0.0)
    for part in prange(parts):  # part … of the rows lo … hi, on a thread of its own
        first = lo + (hi - lo) * part // parts
        last = lo + (hi - lo) * (part + 1) // parts
        acc = np.empty(width, dtype=np.float32)
        cen = np.empty(2 * width, dtype=np.float32)
        for i in range(first, last):
            m = moved[i]
            for c in range(width):
                cen[c] = m[c] - zero
                cen[width + c] = m[width + c] - bias_d[c]
            acc[:] = zero
            j = 0
            while j + 3 < k:  # four neighbours per pass over the channels: acc is read and written
                # once for four products, still added one at a time in rank order (bit for bit the
                # one-rank loop; 1.20–1.28× faster on 1 000 × 16 rows, a `/tmp` script)
                t0, t1, t2, t3 = table[idx[i, j]], table[idx[i, j + 1]], table[idx[i, j + 2]], table[idx[i, j + 3]]
                for c in range(width):
                    ce, cw = cen[c], cen[width + c]
                    e0, w0 = t0[c] - ce, t0[width + c] - cw
                    e1, w1 = t1[c] - ce, t1[width + c] - cw
                    e2, w2 = t2[c] - ce, t2[width + c] - cw
                    e3, w3 = t3[c] - ce, t3[width + c] - cw
                    e0, w0 = zero if e0 < zero else e0, zero if w0 < zero else w0
                    e1, w1 = zero if e1 < zero else e1, zero if w1 < zero else w1
                    e2, w2 = zero if e2 < zero else e2, zero if w2 < zero else w2
                    e3, w3 = zero if e3 < zero else e3, zero if w3 < zero else w3
                    a = acc[c] + e0 * w0
                    a = a + e1 * w1
                    a = a + e2 * w2
                    acc[c] = a + e3 * w3
                j += 4
            for r in range(j, k):
                t = table[idx[i, r]]
                for c in range(width):
                    e = t[c] - cen[c]
                    w = t[width + c] - cen[width + c]
                    e = zero if e < zero else e
                    w = zero if w < zero else w
                    acc[c] += e * w
            o, f = out[i], feats[i]
            for c in range(width):
                o[c] = acc[c]
            for c in range(cin):
                o[width + c] = f[c]


def _depthwise(x: np.ndarray, idx: np.ndarray, taps: np.ndarray, bias: np.ndarray,
               out: np.ndarray, lo: int, hi: int, parts: int) -> None:  # pragma: no cover - compiled
    """ReLU(Σ_j taps[j, c] · x[nbr_j, c] + bias[c]): a depthwise window (multiplier 1; a wider
    one runs on its input channels repeated, as eager does). Shapes: taps (K, C), bias (C,)."""
    count, channels = taps.shape
    zero = np.float32(0.0)
    for part in prange(parts):  # part … of the rows lo … hi, on a thread of its own
        first = lo + (hi - lo) * part // parts
        last = lo + (hi - lo) * (part + 1) // parts
        acc = np.empty(channels, dtype=np.float32)
        for i in range(first, last):
            xr = x[idx[i, 0]]
            t = taps[0]
            for c in range(channels):
                acc[c] = xr[c] * t[c]
            j = 1
            while j + 1 < count:  # two taps per pass, added one at a time (bit for bit)
                x0, x1, t0, t1 = x[idx[i, j]], x[idx[i, j + 1]], taps[j], taps[j + 1]
                for c in range(channels):
                    a = acc[c] + x0[c] * t0[c]
                    acc[c] = a + x1[c] * t1[c]
                j += 2
            for r in range(j, count):
                xr = x[idx[i, r]]
                t = taps[r]
                for c in range(channels):
                    acc[c] += xr[c] * t[c]
            o = out[i]
            for c in range(channels):
                v = acc[c] + bias[c]
                o[c] = zero if v < zero else v


def _window_sum(taps: np.ndarray, idx: np.ndarray, bias: np.ndarray, out: np.ndarray,
                lo: int, hi: int, parts: int) -> None:  # pragma: no cover - compiled
    """ReLU(Σ_j taps[nbr_j, j] + bias): a dense window convolution after its matrix product,
    ``taps`` (M, K, C_out) the K taps' outputs of every point. ``out`` (M, C_out · m): each
    channel written m times in a row (channel c at c·m … c·m + m − 1), the input a depthwise
    window of multiplier m reads (eager's ``repeat_interleave``)."""
    count, c_out = taps.shape[1], taps.shape[2]
    rep = out.shape[1] // c_out
    zero = np.float32(0.0)
    for part in prange(parts):  # part … of the rows lo … hi, on a thread of its own
        first = lo + (hi - lo) * part // parts
        last = lo + (hi - lo) * (part + 1) // parts
        acc = np.empty(c_out, dtype=np.float32)
        for i in range(first, last):
            t = taps[idx[i, 0], 0]
            for c in range(c_out):
                acc[c] = t[c]
            j = 1
            while j + 1 < count:  # two taps per pass, added one at a time (bit for bit)
                t0, t1 = taps[idx[i, j], j], taps[idx[i, j + 1], j + 1]
                for c in range(c_out):
                    a = acc[c] + t0[c]
                    acc[c] = a + t1[c]
                j += 2
            for r in range(j, count):
                t = taps[idx[i, r], r]
                for c in range(c_out):
                    acc[c] += t[c]
            o = out[i]
            if rep == 1:
                for c in range(c_out):
                    v = acc[c] + bias[c]
                    o[c] = zero if v < zero else v
            else:
                for c in range(c_out):
                    v = acc[c] + bias[c]
                    v = zero if v < zero else v
                    for m in range(rep):
                        o[c * rep + m] = v


def _attention(x: np.ndarray, idx: np.ndarray, seg: np.ndarray, weight: np.ndarray, total: np.ndarray,
               c0: np.ndarray, c1: np.ndarray, spatial: np.ndarray, pooled: np.ndarray,
               out: np.ndarray, parts: int) -> None:  # pragma: no cover - compiled
    """The attention module (C_attention then S_attention, eqs. 1–4) on a row of samples; the
    poolings over the points in one part, the row-wise steps in ``parts``."""
    rows, channels = x.shape
    samples = total.shape[0]
    hidden = c0.shape[0]
    zero, one = np.float32(0.0), np.float32(1.0)
    sums = np.zeros((samples, channels), dtype=np.float32)
    peak = np.full((samples, channels), -np.inf, dtype=np.float32)
    for i in range(rows):
        s = seg[i]
        for c in range(channels):
            v = x[i, c]
            sums[s, c] += v * weight[i]
            if v > peak[s, c]:
                peak[s, c] = v
    gate = np.empty((samples, channels), dtype=np.float32)
    mid = np.empty(hidden, dtype=np.float32)
    for s in range(samples):
        for c in range(channels):
            sums[s, c] = sums[s, c] / total[s]
        for c in range(channels):
            gate[s, c] = zero
        for branch in range(2):
            pool = sums if branch == 0 else peak
            for h in range(hidden):
                a = zero
                for c in range(channels):
                    a += c0[h, c] * pool[s, c]
                mid[h] = zero if a < zero else a
            for c in range(channels):
                a = zero
                for h in range(hidden):
                    a += c1[c, h] * mid[h]
                gate[s, c] += a
        for c in range(channels):
            gate[s, c] = one / (one + np.exp(-gate[s, c]))
    inv = np.float32(channels)
    for part in prange(parts):
        for i in range(rows * part // parts, rows * (part + 1) // parts):
            s = seg[i]
            top = -np.inf
            mean = zero
            for c in range(channels):
                v = gate[s, c] * x[i, c]
                out[i, c] = v
                if v > top:
                    top = v
                mean += v
            pooled[i, 0] = top
            pooled[i, 1] = mean / inv
    count = spatial.shape[0]  # (K, 2): tap j's weights for [max; mean]
    for part in prange(parts):  # (after every row's pooled values: the window reads its neighbours')
        for i in range(rows * part // parts, rows * (part + 1) // parts):
            a = zero
            for j in range(count):
                r = idx[i, j]
                a += spatial[j, 0] * pooled[r, 0] + spatial[j, 1] * pooled[r, 1]
            g = one / (one + np.exp(-a))
            for c in range(channels):
                out[i, c] = g * out[i, c]


def _head(per_point: np.ndarray, a1: np.ndarray, a2: np.ndarray, a3: np.ndarray, seg: np.ndarray,
          samples: int, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out = [max over the sample of per_point; a1 + a2 + a3]`` (the global feature and the jumps)."""
    rows, width = per_point.shape
    peak = np.full((samples, width), -np.inf, dtype=np.float32)
    for i in range(rows):
        s = seg[i]
        for c in range(width):
            if per_point[i, c] > peak[s, c]:
                peak[s, c] = per_point[i, c]
    for i in range(rows):
        s = seg[i]
        for c in range(width):
            out[i, c] = peak[s, c]
            out[i, width + c] = (a1[i, c] + a2[i, c]) + a3[i, c]


def _chunks(segments: Segments, rows: int) -> list[tuple[int, int, int, int]]:
    """Consecutive runs of whole samples (row start, row end, first sample, end sample) of at
    most ``rows`` rows each where the samples allow (a larger sample is a run of its own)."""
    seg = segments.seg.numpy()
    starts = np.searchsorted(seg, np.arange(segments.count + 1)).tolist()
    runs, first = [], 0
    for s in range(1, segments.count + 1):
        if starts[s] - starts[first] > rows and s - 1 > first:
            runs.append((starts[first], starts[s - 1], first, s - 1))
            first = s - 1
    runs.append((starts[first], starts[segments.count], first, segments.count))
    return runs


def _segments_of(segments: Segments, lo: int, hi: int, first: int, last: int) -> Segments:
    """The rows lo … hi of ``segments``, samples first … last, numbered from 0."""
    if lo == 0 and first == 0 and last == segments.count:
        return segments
    return Segments(segments.seg[lo:hi] - first, segments.weight[lo:hi], segments.total[first:last], last - first)


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().contiguous().numpy()


class _Weights:
    """The arrays the kernels and products read, taken from a RobotNet once (see :class:`FusedRobotNet`)."""

    def __init__(self, model: Any) -> None:
        self.blocks = [self._block(b) for b in (model.block1, model.block2, model.block3)]
        self.attention = [self._attention(a) for a in (model.attention1, model.attention2, model.attention3)]
        self.global_w, self.global_b = self._linear(model.global_conv)
        self.dp = [self._dp(model.dp1), self._dp(model.dp2)]
        self.classifier = self._linear(model.classifier)

    @staticmethod
    def _linear(conv: Any) -> tuple[torch.Tensor, torch.Tensor | None]:
        w = conv.weight.detach().reshape(conv.out_channels, -1)
        return w, None if conv.bias is None else conv.bias.detach()

    def _block(self, block: Any) -> dict[str, Any]:
        width = block.edge_conv.out_channels
        we = block.edge_conv.weight.detach().reshape(width, -1)
        wd = block.local.delta_conv.weight.detach().reshape(width, 3)
        out = {"moved_t": _np(torch.cat([we[:, :3], wd]).t()), "feat_w": we[:, 3:], "feat_b": block.edge_conv.bias.detach(),
               "bias_d": _np(block.local.delta_conv.bias), "width": width}
        out["third"] = self._dp(block.third) if block.dp else self._linear(block.third)
        return out

    def _dp(self, dp: Any) -> dict[str, Any]:
        dw, pw = dp.depthwise, dp.pointwise
        kk, c_out = pw.kernel_size[0], pw.out_channels
        mult = dw.out_channels // dw.in_channels
        return {"taps": _np(dw.weight[:, 0, :].t()), "bias": _np(dw.bias), "mult": mult,
                "point_w": pw.weight.detach().permute(2, 0, 1).reshape(kk * c_out, pw.in_channels).contiguous(),
                "point_b": _np(pw.bias), "k_point": kk, "c_out": c_out}

    @staticmethod
    def _attention(att: Any) -> dict[str, Any]:
        ca, sa = att.c_attention, att.s_attention
        return {"c0": _np(ca.c0.weight[:, :, 0]), "c1": _np(ca.c1.weight[:, :, 0]),
                "spatial": _np(sa.conv.weight[0].t())}


class FusedRobotNet:
    """RobotNet's inference forward on a row of samples, the glue fused (see the module docstring).

    Call it as ``model.forward_with_neighbours`` (the ``network`` of
    :func:`.segments.forward_distinct`): points (1, M, C_in), idx (1, M, k), segments → (1, M, K).
    """

    @staticmethod
    def supports(model: Any) -> bool:
        """Whether ``model`` is a RobotNet (the only network this runs)."""
        from .networks.robotnet import RobotNet

        return isinstance(model, RobotNet)

    def __init__(self, model: Any) -> None:
        if not self.supports(model):
            raise ParameterError(f"kernels='fused' runs RobotNet only, not {type(model).__name__}")
        self.model = model
        self._kernels = _kernels()
        self._stamp: tuple = ()
        self._w: _Weights | None = None
        # the modules, listed once: walking the module tree for its parameters on every call
        # cost ~0.4 ms, a tenth of a forward at 1 × 1 000 points
        self._modules = list(model.modules())

    def _weights(self) -> _Weights:
        """The weights, read again when a parameter was changed in place or replaced."""
        stamp = tuple((p.data_ptr(), p._version) for m in self._modules for p in m._parameters.values()
                      if p is not None)
        if self._w is None or stamp != self._stamp:
            with torch.no_grad():
                self._w, self._stamp = _Weights(self.model), stamp
        return self._w

    def __call__(self, points: torch.Tensor, idx: torch.Tensor, segments: Segments) -> torch.Tensor:
        if points.dim() != 3 or points.shape[0] != 1 or segments is None:
            raise ParameterError("FusedRobotNet takes one row of samples (1, M, C) with its segments")
        x, ix = points[0].float().contiguous(), idx[0].contiguous()
        with torch.inference_mode():
            parts = [self._forward(x[lo:hi], ix[lo:hi] - lo, _segments_of(segments, lo, hi, first, last))
                     for lo, hi, first, last in _chunks(segments, CHUNK_ROWS)]
            return (parts[0] if len(parts) == 1 else torch.cat(parts)).unsqueeze(0)

    def _forward(self, x: torch.Tensor, idx: torch.Tensor, segments: Segments) -> torch.Tensor:
        w = self._weights()
        kn = self._kernels
        ix = idx.numpy()
        seg = segments.seg.numpy()
        weight = segments.weight.reshape(-1).numpy()
        total = segments.total.reshape(-1).numpy()
        xyz = np.ascontiguousarray(x[:, :3].numpy())
        feats, attended = x, []
        for block, att in zip(w.blocks, w.attention, strict=True):
            h = self._block(block, feats, xyz, ix)
            out = torch.empty_like(h)
            pooled = np.empty((len(h), 2), dtype=np.float32)
            run(kn["attention"], parallel_parts(len(h), PARALLEL_ROWS), h.numpy(), ix, seg, weight, total,
                att["c0"], att["c1"], att["spatial"], pooled, out.numpy())
            attended.append(out)
            feats = out
        per_point = F.linear(torch.cat(attended, -1), w.global_w, w.global_b).relu_()
        head = torch.empty(len(x), 2 * per_point.shape[1])
        kn["head"](per_point.numpy(), *(a.numpy() for a in attended), seg, segments.count, head.numpy())
        y = self._dp(w.dp[1], self._dp(w.dp[0], head, ix, repeat=w.dp[1]["mult"]), ix)
        return F.log_softmax(F.linear(y, *w.classifier), dim=-1)

    def _split(self, kernel: str, rows: int, *args: Any) -> None:
        """Run a row-wise kernel over rows 0 … rows, in as many parts as torch has threads, each
        of at least ``PARALLEL_ROWS`` rows, or in one (:mod:`._threads`)."""
        run(self._kernels[kernel], parallel_parts(rows, PARALLEL_ROWS), *args, 0, rows)

    def _block(self, b: dict[str, Any], feats: torch.Tensor, xyz: np.ndarray, ix: np.ndarray) -> torch.Tensor:
        fpart = F.linear(feats, b["feat_w"], b["feat_b"])
        width, rows = b["width"], len(feats)
        mixed = torch.empty(rows, width + feats.shape[1])
        moved = np.empty((rows, 2 * width), dtype=np.float32)
        table = np.empty((rows, 2 * width), dtype=np.float32)
        self._split("table", rows, xyz, b["moved_t"], fpart.numpy(), moved, table)
        self._split("aggregate", rows, moved, table, b["bias_d"], ix, feats.numpy(), mixed.numpy())
        third = b["third"]
        if isinstance(third, dict):
            return self._dp(third, mixed, ix)
        return F.linear(mixed, *third).relu_()

    def _dp(self, d: dict[str, Any], x: torch.Tensor, ix: np.ndarray, repeat: int = 1) -> torch.Tensor:
        """A DP module; ``repeat``: its output channels each written that many times in a row
        (the input of a DP module whose depthwise window has that multiplier)."""
        if x.shape[1] != len(d["bias"]):  # output channel c·m + j reads input channel c (window_conv's repeat)
            x = x.repeat_interleave(d["mult"], dim=1)
        depth = torch.empty(len(x), len(d["bias"]))
        self._split("depthwise", len(x), x.numpy(), ix, d["taps"], d["bias"], depth.numpy())
        taps = F.linear(depth, d["point_w"])
        out = torch.empty(len(x), d["c_out"] * repeat)
        self._split("window_sum", len(x), taps.numpy().reshape(len(x), d["k_point"], -1), ix, d["point_b"], out.numpy())
        return out
