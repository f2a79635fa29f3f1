"""How the analysis writes numbers and controllers in its Markdown reports."""

NAMES = {'sicard': 'Sicard', 'moreno': 'Moreno', 'dual_ann': 'New (dual ANN)',
         'sign': 'U2 sign (48)', 'shl': 'SHL only', 'lqr': 'LQR'}


def fmt(value, digits=4):
    """Format a metric for a Markdown table ('fell' for None)."""
    if value is None:
        return '-'
    if value != 0.0 and (abs(value) < 1e-3 or abs(value) >= 1e4):
        return f'{value:.{digits - 1}e}'
    return f'{value:.{digits}g}'
