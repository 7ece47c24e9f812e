"""SCSA, Spatial and Channel Synergistic Attention (Si et al., 2024, arXiv 2407.05128).

Follows the official HZAI-ZJNU/SCSA module (avg-pool down-sampling, sigmoid gates), with the
parameter names of that code so its weights map one to one.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn


class SCSA(nn.Module):
    """SMSA (multi-scale 1-D spatial gates along H and W) then PCSA (channel self-attention).

    ``dim`` must be divisible by 4 (the four kernel groups) and by ``head_num``.
    """

    def __init__(
        self,
        dim: int,
        head_num: int = 4,
        window_size: int = 7,
        group_kernel_sizes: Sequence[int] = (3, 5, 7, 9),
        qkv_bias: bool = False,
        attn_drop: float = 0.0,
    ) -> None:
        super().__init__()
        if dim % 4 or dim % head_num:
            raise ValueError(f"SCSA: dim {dim} must be divisible by 4 and by head_num {head_num}")
        if len(group_kernel_sizes) != 4:
            raise ValueError("SCSA: group_kernel_sizes needs exactly four kernel sizes")
        self.dim, self.head_num, self.window_size = dim, head_num, window_size
        self.group_chans = gc = dim // 4
        self.kernel_sizes = tuple(int(k) for k in group_kernel_sizes)
        ks = self.kernel_sizes
        self.local_dwc = nn.Conv1d(gc, gc, ks[0], padding=ks[0] // 2, groups=gc)
        self.global_dwc_s = nn.Conv1d(gc, gc, ks[1], padding=ks[1] // 2, groups=gc)
        self.global_dwc_m = nn.Conv1d(gc, gc, ks[2], padding=ks[2] // 2, groups=gc)
        self.global_dwc_l = nn.Conv1d(gc, gc, ks[3], padding=ks[3] // 2, groups=gc)
        self.norm_h = nn.GroupNorm(4, dim)
        self.norm_w = nn.GroupNorm(4, dim)
        self.norm = nn.GroupNorm(1, dim)
        self.q = nn.Conv2d(dim, dim, 1, bias=qkv_bias, groups=dim)
        self.k = nn.Conv2d(dim, dim, 1, bias=qkv_bias, groups=dim)
        self.v = nn.Conv2d(dim, dim, 1, bias=qkv_bias, groups=dim)
        self.attn_drop = attn_drop
        self.scale = (dim // head_num) ** -0.5

    def _group_kernel(self) -> tuple[torch.Tensor, torch.Tensor, int]:
        """The four depthwise 1-D kernels as one: each zero-padded, centred, to the largest size.

        A k-tap kernel centred in K taps with zeros around it computes the same sums as the
        k-tap conv with padding k//2, so one conv1d call replaces four (the per-direction cost
        of SMSA is dominated by call overhead, not arithmetic).
        """
        convs = (self.local_dwc, self.global_dwc_s, self.global_dwc_m, self.global_dwc_l)
        kmax = max(self.kernel_sizes)
        weights = [
            F.pad(c.weight, ((kmax - k) // 2, (kmax - k) // 2))
            for c, k in zip(convs, self.kernel_sizes, strict=True)
        ]
        return torch.cat(weights, 0), torch.cat([c.bias for c in convs if c.bias is not None], 0), kmax

    def forward(self, x: torch.Tensor, residual: torch.Tensor | None = None) -> torch.Tensor:
        """SCSA(x), or SCSA(x) + ``residual`` fused into the last multiply (one pass less)."""
        b, c, h, w = x.shape
        # Work on the (B, H, W, C) view: free for channels-last input, and there the directional
        # means and the broadcast gates run along contiguous memory (on the NCHW-strided view
        # of a channels-last tensor, torch's reductions are ~50x slower).
        xp = x.permute(0, 2, 3, 1)
        weight, bias, kmax = self._group_kernel()
        m_h = xp.mean(dim=2).transpose(1, 2)  # B, C, H
        m_w = xp.mean(dim=1).transpose(1, 2)  # B, C, W
        if h == w:  # both directions in one call (shared kernels, batch axis stacked)
            a = F.conv1d(torch.cat([m_h, m_w], 0), weight, bias, padding=kmax // 2, groups=c)
            a_h, a_w = a[:b], a[b:]
        else:
            a_h = F.conv1d(m_h, weight, bias, padding=kmax // 2, groups=c)
            a_w = F.conv1d(m_w, weight, bias, padding=kmax // 2, groups=c)
        # Gates in the feature dtype: under bf16 autocast GroupNorm returns fp32, and an fp32
        # gate would promote every full-size product to fp32 (twice the memory traffic).
        a_h = torch.sigmoid(self.norm_h(a_h)).to(x.dtype).transpose(1, 2).unsqueeze(2)  # B,H,1,C
        a_w = torch.sigmoid(self.norm_w(a_w)).to(x.dtype).transpose(1, 2).unsqueeze(1)  # B,1,W,C
        xs = xp * a_h.contiguous() * a_w.contiguous()  # B, H, W, C

        # PCSA: attention between channels on the window-pooled map.
        xs_nchw = xs.permute(0, 3, 1, 2)
        if self.window_size > 0:
            y = F.avg_pool2d(xs_nchw, self.window_size, self.window_size)
        else:
            y = xs_nchw.mean(dim=(2, 3), keepdim=True)
        y = self.norm(y).flatten(2)  # B, C, N
        # q/k/v are depthwise 1×1 convs, i.e. one scale (and bias) per channel: apply them so.
        qkv = [y * m.weight.view(1, c, 1) for m in (self.q, self.k, self.v)]
        if self.q.bias is not None:
            qkv = [
                t + m.bias.view(1, c, 1) for t, m in zip(qkv, (self.q, self.k, self.v), strict=True)
            ]
        hd = c // self.head_num
        q, k, v = (t.reshape(b, self.head_num, hd, -1) for t in qkv)
        # mean_N(attn @ v) == attn @ mean_N(v): the mean is linear, so average v first.
        v = v.mean(dim=-1, keepdim=True)
        attn = (q @ k.transpose(-2, -1) * self.scale).softmax(dim=-1)
        if self.training and self.attn_drop > 0:
            attn = F.dropout(attn, self.attn_drop)
        gate = torch.sigmoid(attn @ v).view(b, 1, 1, c).to(x.dtype)
        if residual is None:
            out = (xs * gate).permute(0, 3, 1, 2)
        else:
            out = torch.addcmul(residual.permute(0, 2, 3, 1), xs, gate).permute(0, 3, 1, 2)
        return out if x.is_contiguous(memory_format=torch.channels_last) else out.contiguous()
