"""Back-propagation through a frozen network that stores almost nothing for it.

The sender's gradient must pass through f_R (SPEC 3), but f_R's weights never learn. Autograd
does not know that ahead of time: every convolution keeps its input for a weight gradient
nobody asks for, and every ReLU6 keeps a float copy of its input. On EfficientNet-Lite0 at
64 px that is ~180 MB for one step of 32 canvases, and a training iteration holds seven.

Inside ``frozen_ops()`` a convolution or linear layer whose weight needs no gradient keeps
only its weight (already in memory), a clamp-style activation a one-byte mask, a max-pool its
indices. The same kernels compute the same input gradient (``convolution_backward`` asked
for its input output alone, as autograd itself asks it when the weight is frozen), so the
gradients are bit-identical to plain autograd's (tests check it): on EfficientNet-Lite0,
15 MB a step instead of 180 MB.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch.overrides import TorchFunctionMode


def _pair(v) -> list[int]:
    return [v, v] if isinstance(v, int) else list(v)


class _InputGradConv(torch.autograd.Function):
    """conv2d whose backward returns the input gradient alone, storing no activation."""

    @staticmethod
    def forward(ctx, x, weight, bias, stride, padding, dilation, groups):
        ctx.save_for_backward(weight)
        ctx.shape = x.shape
        ctx.args = (_pair(stride), _pair(padding), _pair(dilation), groups)
        return F.conv2d(x, weight, bias, stride, padding, dilation, groups)

    @staticmethod
    def backward(ctx, grad):
        (weight,) = ctx.saved_tensors
        stride, padding, dilation, groups = ctx.args
        x = grad.new_empty(1).expand(ctx.shape)  # only its shape is read
        gx = torch.ops.aten.convolution_backward(
            grad,
            x,
            weight,
            None,
            stride,
            padding,
            dilation,
            False,
            [0, 0],
            groups,
            [True, False, False],
        )[0]
        return gx, None, None, None, None, None, None


class _InputGradLinear(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, weight, bias):
        ctx.save_for_backward(weight)
        return F.linear(x, weight, bias)

    @staticmethod
    def backward(ctx, grad):
        (weight,) = ctx.saved_tensors
        return grad.matmul(weight), None, None


class _MaskedClamp(torch.autograd.Function):
    """clamp(x, lo, hi) (hi None: relu) keeping a bool mask of where the gradient passes.

    The masks are those of aten's backward kernels, NaN included: hardtanh passes the
    gradient unless x <= lo or x >= hi, relu (threshold_backward) unless x <= 0."""

    @staticmethod
    def forward(ctx, x, lo, hi):
        if hi is None:
            ctx.save_for_backward(~(x <= lo))
            return x.clamp_min(lo)
        ctx.save_for_backward(~((x <= lo) | (x >= hi)))
        return x.clamp(lo, hi)

    @staticmethod
    def backward(ctx, grad):
        (mask,) = ctx.saved_tensors
        return grad * mask, None, None


class _IndexMaxPool(torch.autograd.Function):
    """max_pool2d keeping only its argmax indices (autograd also keeps the input)."""

    @staticmethod
    def forward(ctx, x, kernel, stride, padding, dilation, ceil_mode):
        out, idx = F.max_pool2d(
            x, kernel, stride, padding, dilation, ceil_mode, return_indices=True
        )
        ctx.save_for_backward(idx)
        ctx.shape = x.shape
        ctx.args = (
            _pair(kernel),
            _pair(stride or kernel),
            _pair(padding),
            _pair(dilation),
            ceil_mode,
        )
        return out

    @staticmethod
    def backward(ctx, grad):
        (idx,) = ctx.saved_tensors
        x = grad.new_empty(1).expand(ctx.shape)  # only its shape is read
        gx = torch.ops.aten.max_pool2d_with_indices_backward(grad, x, *ctx.args, idx)
        return gx, None, None, None, None, None


def _arg(args, kwargs, i, name, default):
    return args[i] if len(args) > i else kwargs.get(name, default)


class frozen_ops(TorchFunctionMode):
    """While active, frozen layers on inputs that need a gradient store only what the input
    gradient needs (see the module docstring); everything else runs as usual."""

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        x = args[0] if args else None
        if not (isinstance(x, torch.Tensor) and x.requires_grad and torch.is_grad_enabled()):
            return func(*args, **kwargs)
        if func in (F.conv2d, torch.conv2d):
            weight = _arg(args, kwargs, 1, "weight", None)
            padding = _arg(args, kwargs, 4, "padding", 0)
            if not weight.requires_grad and not isinstance(padding, str):
                bias = _arg(args, kwargs, 2, "bias", None)
                if bias is None or not bias.requires_grad:
                    return _InputGradConv.apply(
                        x,
                        weight,
                        bias,
                        _arg(args, kwargs, 3, "stride", 1),
                        padding,
                        _arg(args, kwargs, 5, "dilation", 1),
                        _arg(args, kwargs, 6, "groups", 1),
                    )
        elif func is F.linear:
            weight, bias = (
                _arg(args, kwargs, 1, "weight", None),
                _arg(args, kwargs, 2, "bias", None),
            )
            if not weight.requires_grad and (bias is None or not bias.requires_grad):
                return _InputGradLinear.apply(x, weight, bias)
        elif func is F.hardtanh:
            lo, hi = _arg(args, kwargs, 1, "min_val", -1.0), _arg(args, kwargs, 2, "max_val", 1.0)
            return _MaskedClamp.apply(x, lo, hi)
        elif func is F.max_pool2d and not _arg(args, kwargs, 6, "return_indices", False):
            return _IndexMaxPool.apply(
                x,
                _arg(args, kwargs, 1, "kernel_size", None),
                _arg(args, kwargs, 2, "stride", None),
                _arg(args, kwargs, 3, "padding", 0),
                _arg(args, kwargs, 4, "dilation", 1),
                _arg(args, kwargs, 5, "ceil_mode", False),
            )
        elif func is F.relu6:
            return _MaskedClamp.apply(x, 0.0, 6.0)
        elif func in (F.relu, torch.relu, torch.relu_):
            return _MaskedClamp.apply(x, 0.0, None)
        return func(*args, **kwargs)
