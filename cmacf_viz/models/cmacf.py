"""CMACF-Net (Li et al., CMC 85(2), 2025) as specified in docs/cmacf-net-spec.md.

QMGAM ×3 encoder (32/64/128, strides 1/2/2) → CCI at 1/4 resolution (LGCR ‖ MSACF, fused by a
1×1 conv) → U-Net decoder of EUCBs with skips from the QMGAMs → four linear 1×1 heads.
Every choice the paper leaves open ([G] in the spec) is a constructor option whose default is
the spec's; the paper's Table 5 ablations are options too and registered as names.
"""

from __future__ import annotations

from functools import partial
from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn

from cmacf_viz.models.base import GraspMaps, GraspNet, xavier_init
from cmacf_viz.models.blocks import (
    ELA,
    EUCB,
    SCSA,
    ConvBnAct,
    MobileViTBlock,
    SimAM,
    SKConv,
    apply_conv,
)
from cmacf_viz.models.registry import ModelInfo, register_model

BranchA = Literal["cbr", "dwpw"]
Fusion = Literal["softmax", "sum"]
SkipMode = Literal["concat3", "concat1", "add"]
MsacfPool = Literal["spatial", "channel"]
Upsample = Literal["eucb", "convtranspose"]


class QMGAM(nn.Module):
    """Stem CBR(3, s) → (fine branch A ‖ SKConv branch B) → weighted sum → SCSA → + stem.

    ``plain=True`` is the paper's "QMGAM → plain conv" ablation: stem and branch A only.
    """

    def __init__(
        self,
        c_in: int,
        c_out: int,
        stride: int,
        branch_a: BranchA = "cbr",
        fusion: Fusion = "softmax",
        residual: bool = True,
        scsa_heads: int = 4,
        scsa_window: int = 7,
        plain: bool = False,
    ) -> None:
        super().__init__()
        self.plain, self.residual, self.fusion = plain, residual, fusion
        self.stem = ConvBnAct(c_in, c_out, 3, stride)
        if branch_a == "cbr":
            self.branch_a: nn.Module = ConvBnAct(c_out, c_out, 3)
        elif branch_a == "dwpw":
            self.branch_a = nn.Sequential(
                ConvBnAct(c_out, c_out, 3, groups=c_out), ConvBnAct(c_out, c_out, 1)
            )
        else:
            raise ValueError(f"QMGAM: branch_a must be 'cbr' or 'dwpw', not {branch_a!r}")
        if plain:
            return
        self.branch_b = SKConv(c_out)
        if fusion == "softmax":  # equal weights at init (zeros → softmax ½, ½)
            self.fusion_logits = nn.Parameter(torch.zeros(2))
        elif fusion != "sum":
            raise ValueError(f"QMGAM: fusion must be 'softmax' or 'sum', not {fusion!r}")
        self.scsa = SCSA(c_out, head_num=scsa_heads, window_size=scsa_window)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        s = self.stem(x)
        a = self.branch_a(s)
        if self.plain:
            return a
        if self.fusion == "softmax":  # F = w_A·A + w_B·B, w_B folded into SK's selection
            w = self.fusion_logits.softmax(0)
            f = self.branch_b(s, scale=w[1], add=a * w[0])
        else:
            f = self.branch_b(s, add=a)
        return self.scsa(f, residual=s if self.residual else None)


class MSACF(nn.Module):
    """DW 3×3 → PW 1×1 → BN-ReLU = f; gate g from max/mean statistics; SimAM(f·g + x).

    ``pool="spatial"`` (default) takes max and mean over channels (a 1×H×W gate, CBAM's spatial
    form); ``"channel"`` takes them over H×W (a C×1×1 gate), the spec's alternative reading.
    """

    bn_fusion_pairs = (("pwconv", "bn"),)

    def __init__(
        self, channels: int, pool: MsacfPool = "spatial", simam_lambda: float = 1e-4
    ) -> None:
        super().__init__()
        c = channels
        self.pool = pool
        self.dwconv = nn.Conv2d(c, c, 3, padding=1, groups=c, bias=False)
        self.pwconv = nn.Conv2d(c, c, 1, bias=False)
        self.bn = nn.BatchNorm2d(c)
        self.act = nn.ReLU(inplace=True)
        if pool == "spatial":
            self.gate = nn.Conv2d(2, 1, 1)
        elif pool == "channel":
            self.gate = nn.Conv2d(2 * c, c, 1)
        else:
            raise ValueError(f"MSACF: pool must be 'spatial' or 'channel', not {pool!r}")
        self.simam = SimAM(simam_lambda)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.act(self.bn(apply_conv(self.pwconv, self.dwconv(x))))
        if self.pool == "spatial":
            stats = torch.cat([f.amax(dim=1, keepdim=True), f.mean(dim=1, keepdim=True)], dim=1)
        else:
            stats = torch.cat(
                [f.amax(dim=(2, 3), keepdim=True), f.mean(dim=(2, 3), keepdim=True)], 1
            )
        g = torch.sigmoid(self.gate(stats))
        return self.simam(torch.addcmul(x, f, g))


class LGCR(nn.Module):
    """ELA (local filtering) → MobileViT block (global interaction), plus the input."""

    def __init__(
        self,
        channels: int,
        dim: int = 144,
        depth: int = 2,
        heads: int = 4,
        mlp_ratio: float = 2.0,
        patch_size: int = 2,
        residual: bool = True,
    ) -> None:
        super().__init__()
        self.residual = residual
        self.ela = ELA(channels, kernel_size=7, norm_groups=16)
        self.mvit = MobileViTBlock(channels, dim, depth, heads, mlp_ratio, patch_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.mvit(self.ela(x))
        return y + x if self.residual else y


class CCI(nn.Module):
    """Cross-scale Context Integration: LGCR and MSACF in parallel, concat, 1×1 conv back to C.

    A disabled branch is an identity shortcut (the paper's ablations), so the fuse conv then
    sees the input twice.
    """

    def __init__(
        self, channels: int, lgcr: nn.Module | None, msacf: nn.Module | None, fuse_norm: bool = True
    ) -> None:
        super().__init__()
        self.lgcr = lgcr if lgcr is not None else nn.Identity()
        self.msacf = msacf if msacf is not None else nn.Identity()
        self.fuse: nn.Module = (
            ConvBnAct(2 * channels, channels, 1)
            if fuse_norm
            else nn.Conv2d(2 * channels, channels, 1, bias=False)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fuse(torch.cat([self.lgcr(x), self.msacf(x)], dim=1))


class UpConvT(nn.Sequential):
    """The "EUCB → transposed conv" ablation: ConvTranspose2d(k4, s2, p1) → BN → ReLU."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__(
            nn.ConvTranspose2d(c_in, c_out, 4, stride=2, padding=1, bias=False),
            nn.BatchNorm2d(c_out),
            nn.ReLU(inplace=True),
        )


class SkipMerge(nn.Module):
    """Merge decoder features with an encoder skip: concat + CBR(3) (default), concat + CBR(1),
    or addition (EMCAD style, no parameters)."""

    def __init__(self, channels: int, mode: SkipMode = "concat3") -> None:
        super().__init__()
        self.mode = mode
        if mode == "concat3":
            self.conv: nn.Module = ConvBnAct(2 * channels, channels, 3)
        elif mode == "concat1":
            self.conv = ConvBnAct(2 * channels, channels, 1)
        elif mode == "add":
            self.conv = nn.Identity()
        else:
            raise ValueError(f"skip_merge must be 'concat3', 'concat1' or 'add', not {mode!r}")

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        if self.mode == "add":
            return x + skip
        return self.conv(torch.cat([x, skip], dim=1))


class CMACFNet(GraspNet):
    """CMACF-Net. Defaults reproduce the spec's default configuration (1.30 M params, 8.3 GMACs).

    Sides must be multiples of 4·``mvit_patch`` (8 by default) and at least 4·``scsa_window``.
    """

    model_name = "cmacf"

    def __init__(
        self,
        input_channels: int = 4,
        widths: tuple[int, int, int] | list[int] = (32, 64, 128),
        # QMGAM [G]
        use_qmgam: bool = True,
        qmgam_branch_a: BranchA = "cbr",
        qmgam_fusion: Fusion = "softmax",
        qmgam_residual: bool = True,
        scsa_heads: int = 4,
        scsa_window: int = 7,
        # CCI / LGCR [G]
        use_lgcr: bool = True,
        lgcr_residual: bool = True,
        mvit_dim: int = 144,
        mvit_depth: int = 2,
        mvit_heads: int = 4,
        mvit_mlp_ratio: float = 2.0,
        mvit_patch: int = 2,
        # CCI / MSACF [G]
        use_msacf: bool = True,
        msacf_pool: MsacfPool = "spatial",
        simam_lambda: float = 1e-4,
        cci_fuse_norm: bool = True,
        # decoder [G]
        upsample: Upsample = "eucb",
        skip_merge: SkipMode = "concat3",
        skip_bottleneck: bool = False,
        head_dropout: float = 0.0,
        pad_input: bool = False,
    ) -> None:
        super().__init__(input_channels, pad_input, min_size=4 * max(scsa_window, 1))
        c1, c2, c3 = (int(w) for w in widths)
        self.config = dict(
            input_channels=input_channels,
            widths=[c1, c2, c3],
            use_qmgam=use_qmgam,
            qmgam_branch_a=qmgam_branch_a,
            qmgam_fusion=qmgam_fusion,
            qmgam_residual=qmgam_residual,
            scsa_heads=scsa_heads,
            scsa_window=scsa_window,
            use_lgcr=use_lgcr,
            lgcr_residual=lgcr_residual,
            mvit_dim=mvit_dim,
            mvit_depth=mvit_depth,
            mvit_heads=mvit_heads,
            mvit_mlp_ratio=mvit_mlp_ratio,
            mvit_patch=mvit_patch,
            use_msacf=use_msacf,
            msacf_pool=msacf_pool,
            simam_lambda=simam_lambda,
            cci_fuse_norm=cci_fuse_norm,
            upsample=upsample,
            skip_merge=skip_merge,
            skip_bottleneck=skip_bottleneck,
            head_dropout=head_dropout,
            pad_input=pad_input,
        )
        self._stride = 4 * mvit_patch if use_lgcr else 4
        qmgam = partial(
            QMGAM,
            branch_a=qmgam_branch_a,
            fusion=qmgam_fusion,
            residual=qmgam_residual,
            scsa_heads=scsa_heads,
            scsa_window=scsa_window,
            plain=not use_qmgam,
        )
        self.qmgam1 = qmgam(input_channels, c1, 1)
        self.qmgam2 = qmgam(c1, c2, 2)
        self.qmgam3 = qmgam(c2, c3, 2)
        lgcr = (
            LGCR(c3, mvit_dim, mvit_depth, mvit_heads, mvit_mlp_ratio, mvit_patch, lgcr_residual)
            if use_lgcr
            else None
        )
        msacf = MSACF(c3, msacf_pool, simam_lambda) if use_msacf else None
        self.cci = CCI(c3, lgcr, msacf, cci_fuse_norm)
        self.bottleneck_merge = ConvBnAct(2 * c3, c3, 1) if skip_bottleneck else None
        if upsample == "eucb":
            self.up1: nn.Module = EUCB(c3, c2)
            self.up2: nn.Module = EUCB(c2, c1)
        elif upsample == "convtranspose":
            self.up1, self.up2 = UpConvT(c3, c2), UpConvT(c2, c1)
        else:
            raise ValueError(f"upsample must be 'eucb' or 'convtranspose', not {upsample!r}")
        self.merge1 = SkipMerge(c2, skip_merge)
        self.merge2 = SkipMerge(c1, skip_merge)
        self.head_dropout = nn.Dropout(head_dropout) if head_dropout > 0 else nn.Identity()
        self.pos_output = nn.Conv2d(c1, 1, 1)
        self.cos_output = nn.Conv2d(c1, 1, 1)
        self.sin_output = nn.Conv2d(c1, 1, 1)
        self.width_output = nn.Conv2d(c1, 1, 1)
        xavier_init(self)

    @property
    def stride(self) -> int:
        return self._stride

    def forward_maps(self, x: torch.Tensor) -> GraspMaps:
        # Channels-last throughout: the depthwise/grouped convs, the 1×1 convs (as GEMMs) and
        # the attention gates are all faster on it; values are the same in either layout.
        x = x.contiguous(memory_format=torch.channels_last)
        s1 = self.qmgam1(x)
        s2 = self.qmgam2(s1)
        x3 = self.qmgam3(s2)
        y = self.cci(x3)
        if self.bottleneck_merge is not None:
            y = self.bottleneck_merge(torch.cat([y, x3], dim=1))
        y = self.merge1(self.up1(y), s2)
        y = self.head_dropout(self.merge2(self.up2(y), s1))
        return self._heads(y)

    def _heads(self, y: torch.Tensor) -> GraspMaps:
        """The four 1×1 heads as one 32→4 GEMM over the pixels (one read of ``y``, not four)."""
        heads = (self.pos_output, self.cos_output, self.sin_output, self.width_output)
        w = torch.cat([h.weight.flatten(1) for h in heads], 0)
        b = torch.cat([h.bias for h in heads if h.bias is not None], 0)  # all four have one (F.linear checks)
        out = F.linear(y.permute(0, 2, 3, 1), w, b).permute(0, 3, 1, 2)
        return GraspMaps(*(m.contiguous() for m in out.split(1, dim=1)))


def _info(name: str, description: str, **defaults) -> ModelInfo:
    return ModelInfo(
        name=name,
        input_channels=4,
        modality="rgbd",
        input_size=224,
        stride=8 if defaults.get("use_lgcr", True) else 4,
        description=description,
        reference_params=None,
        paper="doi:10.32604/cmc.2025.066740",
        defaults=defaults,
    )


@register_model(_info("cmacf", "CMACF-Net: QMGAM encoder, CCI (LGCR ‖ MSACF), EUCB U-Net decoder"))
def cmacf(**cfg) -> CMACFNet:
    return CMACFNet(**cfg)


@register_model(
    _info("cmacf-no-qmgam", "ablation: QMGAM → plain conv (stem + branch A)", use_qmgam=False)
)
def cmacf_no_qmgam(**cfg) -> CMACFNet:
    return CMACFNet(**cfg)


@register_model(_info("cmacf-no-lgcr", "ablation: LGCR → identity shortcut", use_lgcr=False))
def cmacf_no_lgcr(**cfg) -> CMACFNet:
    return CMACFNet(**cfg)


@register_model(_info("cmacf-no-msacf", "ablation: MSACF → identity shortcut", use_msacf=False))
def cmacf_no_msacf(**cfg) -> CMACFNet:
    return CMACFNet(**cfg)


@register_model(
    _info(
        "cmacf-no-eucb",
        "ablation: EUCB → ConvTranspose2d(k4, s2) + BN + ReLU",
        upsample="convtranspose",
    )
)
def cmacf_no_eucb(**cfg) -> CMACFNet:
    return CMACFNet(**cfg)
