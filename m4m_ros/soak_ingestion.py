"""Soak: scene_ingestion's memory (RSS) under a steady stream of identical detections.

    python -m m4m_ros.soak_ingestion [--minutes 10] [--rate 30] [--scene 100013]
        [--interval 5] [--warmup 30] [--domain-id 102] [--out bench/results/soak_ingestion/]

starts ``scene_ingestion`` (``config/scene_ingestion.yaml``) and ``scene_publisher`` (the scene
at ``--rate`` Hz) as processes on loopback, lets them run ``--warmup`` seconds, then samples the
ingestion process's ``VmRSS`` from ``/proc`` every ``--interval`` seconds for ``--minutes``.
It writes ``samples.csv`` (elapsed s, RSS bytes) and ``README.md`` (machine, date, commit,
command, RSS at the start and end, the largest, the least-squares slope) to ``--out``, and exits
0 if the RSS stayed within ``--bound`` MB of the first sample, else 1 (2 if a node died or no
scene was published). The nodes' logs go to a temporary folder, named on failure.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from m4m_ros.bringup import default_config_dir
from m4m_ros.measure import NodeProcesses, rss_bytes, setup_lines

MB = 1e6


def slope_per_minute(samples: Sequence[tuple[float, int]]) -> float:
    """Least-squares slope of RSS over time, bytes per minute (0 for fewer than two samples)."""
    if len(samples) < 2:
        return 0.0
    ts = [t for t, _ in samples]
    rs = [float(r) for _, r in samples]
    mt, mr = sum(ts) / len(ts), sum(rs) / len(rs)
    var = sum((t - mt) ** 2 for t in ts)
    cov = sum((t - mt) * (r - mr) for t, r in zip(ts, rs, strict=True))
    return 60.0 * cov / var if var > 0 else 0.0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='python -m m4m_ros.soak_ingestion',
        description='scene_ingestion RSS over a soak of identical detections',
    )
    parser.add_argument('--minutes', type=float, default=10.0, help='sampling time, minutes')
    parser.add_argument('--rate', type=float, default=30.0, help='detections rate, Hz')
    parser.add_argument('--scene', default='100013', help='scene file or reference id')
    parser.add_argument('--interval', type=float, default=5.0, help='sampling period, s')
    parser.add_argument('--warmup', type=float, default=30.0, help='seconds before sampling')
    parser.add_argument('--bound', type=float, default=2.0, help='allowed RSS growth, MB')
    parser.add_argument('--domain-id', type=int, default=102, help='ROS_DOMAIN_ID')
    parser.add_argument(
        '--out', type=Path, default=Path('bench/results/soak_ingestion'), help='output folder'
    )
    return parser


def _report(
    samples: list[tuple[float, int]], args: argparse.Namespace, setup: list[str]
) -> tuple[str, bool]:
    start, end = samples[0][1], samples[-1][1]
    largest = max(r for _, r in samples)
    slope = slope_per_minute(samples)
    ok = largest - start <= args.bound * MB
    verdict = 'flat' if ok else 'growing'
    lines = [
        '# scene_ingestion soak: RSS under identical detections',
        '',
        *setup,
        f'- Load: scene {args.scene} published by scene_publisher at {args.rate:g} Hz; '
        f'{args.warmup:g} s warm-up, then {args.minutes:g} min sampled every {args.interval:g} s '
        f'({len(samples)} samples, `samples.csv`)',
        '',
        '| RSS start | RSS end | RSS max | max - start | slope |',
        '|---|---|---|---|---|',
        f'| {start / MB:.2f} MB | {end / MB:.2f} MB | {largest / MB:.2f} MB | '
        f'{(largest - start) / MB:+.3f} MB | {slope / 1e3:+.2f} kB/min |',
        '',
        f'Verdict: {verdict} (bound: max - start <= {args.bound:g} MB).',
        '',
    ]
    return '\n'.join(lines), ok


def main(argv: Sequence[str] | None = None) -> int:
    """Run the soak; 0 if scene_ingestion's RSS stayed within the bound."""
    args = _parser().parse_args(argv)
    started = datetime.datetime.now(datetime.UTC)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    nodes = NodeProcesses(args.domain_id, Path(tempfile.mkdtemp(prefix='m4m_soak_')))
    config = default_config_dir()
    samples: list[tuple[float, int]] = []
    argv_line = ['m4m_ros.soak_ingestion', *(sys.argv[1:] if argv is None else argv)]
    setup = setup_lines(started, argv_line)
    try:
        pid = nodes.start(
            'scene_ingestion',
            'm4m_ros.nodes.scene_ingestion',
            ['--params-file', str(config / 'scene_ingestion.yaml')],
        )
        nodes.start(
            'scene_publisher',
            'm4m_ros.nodes.scene_publisher',
            ['-p', f"scene:='{args.scene}'", '-p', f'rate:={float(args.rate)}'],
        )
        time.sleep(args.warmup)
        if 'published scene' not in nodes.log('scene_ingestion') or nodes.dead():
            print(f'no scene ingested (dead: {nodes.dead()}); see {nodes.logs}', file=sys.stderr)
            return 2
        begin = time.monotonic()
        end = begin + 60.0 * args.minutes
        while True:
            now = time.monotonic()
            samples.append((now - begin, rss_bytes(pid)))
            print(f'{now - begin:7.1f} s  RSS {samples[-1][1] / MB:.2f} MB', flush=True)
            if now >= end or nodes.dead():
                break
            time.sleep(min(args.interval, max(end - now, 0.0)))
        if nodes.dead():
            print(f'a node died: {nodes.dead()}; see {nodes.logs}', file=sys.stderr)
            return 2
    finally:
        nodes.stop()
    (out / 'samples.csv').write_text(
        'elapsed_s,rss_bytes\n' + ''.join(f'{t:.1f},{r}\n' for t, r in samples)
    )
    text, ok = _report(samples, args, setup)
    (out / 'README.md').write_text(text)
    print(text)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
