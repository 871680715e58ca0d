"""Back-propagation through a frozen network without storing its inputs for weight gradients.

The sender's gradient must pass through f_R (SPEC 3), but f_R's weights never learn. Autograd
does not know that ahead of time: every convolution keeps its input for a weight gradient
nobody asks for. On EfficientNet-Lite0 at 64 px that is 180 MB stored for one step of 32
canvases, and a training iteration holds seven.

Inside ``frozen_ops()`` a convolution or linear layer whose weight needs no gradient keeps
only its weight (already in memory), and a max-pool only its indices. The same kernels
compute the same input gradient (``convolution_backward`` asked for its input output alone,
as autograd itself asks it when the weight is frozen), so the gradients are bit-identical
to plain autograd's (tests check it): on EfficientNet-Lite0, 61 MB a step instead of 180 MB
(what is left is each ReLU6's input, which its own backward needs). One-byte masks for the
ReLU6s would leave 15 MB, but computing them made a training step ~25 % slower on CPU.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch.overrides import TorchFunctionMode


def _pair(v) -> list[int]:
    return [v, v] if isinstance(v, int) else list(v)


def _stand_in(like: torch.Tensor, shape, stride) -> torch.Tensor:
    """An unwritten tensor with the input's shape and strides: the backward kernels read its
    layout, never its values. (An expanded 1-element tensor has the shape too, but its zero
    strides send mkldnn to a path up to 20x slower, with a copy and a contiguous result.)"""
    return torch.empty_strided(shape, stride, dtype=like.dtype, device=like.device)


class _InputGradConv(torch.autograd.Function):
    """conv2d whose backward returns the input gradient alone, storing no activation."""

    @staticmethod
    def forward(ctx, x, weight, bias, stride, padding, dilation, groups):
        ctx.save_for_backward(weight)
        ctx.layout = (x.shape, x.stride())
        ctx.args = (_pair(stride), _pair(padding), _pair(dilation), groups)
        out = F.conv2d(x, weight, bias, stride, padding, dilation, groups)
        # under autocast the convolution ran in out.dtype (bf16), not in the weight's: the
        # backward runs in it too, whatever dtype the incoming gradient has
        ctx.dtypes = (out.dtype, x.dtype)
        return out

    @staticmethod
    def backward(ctx, grad):
        (weight,) = ctx.saved_tensors
        stride, padding, dilation, groups = ctx.args
        run, in_dtype = ctx.dtypes
        grad = grad.to(run)
        x = _stand_in(grad, *ctx.layout)
        gx = torch.ops.aten.convolution_backward(
            grad,
            x,
            weight.to(run),
            None,
            stride,
            padding,
            dilation,
            False,
            [0, 0],
            groups,
            [True, False, False],
        )[0]
        return gx.to(in_dtype), None, None, None, None, None, None


class _InputGradLinear(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, weight, bias):
        ctx.save_for_backward(weight)
        out = F.linear(x, weight, bias)
        ctx.dtypes = (out.dtype, x.dtype)  # as the convolution's: autocast may run it in bf16
        return out

    @staticmethod
    def backward(ctx, grad):
        (weight,) = ctx.saved_tensors
        run, in_dtype = ctx.dtypes
        return grad.to(run).matmul(weight.to(run)).to(in_dtype), None, None


class _IndexMaxPool(torch.autograd.Function):
    """max_pool2d keeping only its argmax indices (autograd also keeps the input)."""

    @staticmethod
    def forward(ctx, x, kernel, stride, padding, dilation, ceil_mode):
        out, idx = F.max_pool2d(
            x, kernel, stride, padding, dilation, ceil_mode, return_indices=True
        )
        ctx.save_for_backward(idx)
        ctx.layout = (x.shape, x.stride())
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
        x = _stand_in(grad, *ctx.layout)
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
        elif func is F.max_pool2d and not _arg(args, kwargs, 6, "return_indices", False):
            return _IndexMaxPool.apply(
                x,
                _arg(args, kwargs, 1, "kernel_size", None),
                _arg(args, kwargs, 2, "stride", None),
                _arg(args, kwargs, 3, "padding", 0),
                _arg(args, kwargs, 4, "dilation", 1),
                _arg(args, kwargs, 5, "ceil_mode", False),
            )
        return func(*args, **kwargs)
