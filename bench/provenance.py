"""A benchmark's results file: its figures under the command, the date and the commit."""

import json
import os
import subprocess
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def write_results(name: str, command: str, figures: dict) -> str:
    """
    Write bench/results/``name``.json: the command, today's date, the commit, then ``figures``.

    :return: the path written.
    """
    commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=HERE,
                            capture_output=True, text=True).stdout.strip()
    results = {'command': command, 'date': time.strftime('%Y-%m-%d'), 'commit': commit}
    results.update(figures)
    path = os.path.join(HERE, 'results', f'{name}.json')
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, 'w', encoding='utf-8') as handle:
        json.dump(results, handle, indent=1)
    return path
