"""The parameter reference's tables (docs/parameters.md) from lcbf_core.params (the one declaration).

python scripts/param_tables.py            print them
python scripts/param_tables.py docs/parameters.md  rewrite them in place, between the params markers
"""
import sys

from lcbf_core.params import SECTIONS

BEGIN, END = '<!-- params:begin -->', '<!-- params:end -->'


def table(section):
    rows = ['| parameter | default | range | meaning |', '|---|---|---|---|']
    for p in SECTIONS[section]:
        if p.choices:
            span = ', '.join(p.choices)
        elif p.low is not None:
            span = f'[{p.low}, {p.high}]' if isinstance(p.default, int) else f'[{p.low:g}, {p.high:g}]'
        else:
            span = ''
        flag = ' (read-only)' if p.read_only else ''
        rows.append(f'| `{p.name}` | `{p.default}` | {span} | {p.description}{flag} |')
    return '\n'.join(rows)


def all_tables():
    return '\n'.join(f'### {section}\n\n{table(section)}\n' for section in SECTIONS)


if __name__ == '__main__':
    if len(sys.argv) > 1:
        text = open(sys.argv[1]).read()
        head, rest = text.split(BEGIN)
        _, tail = rest.split(END)
        open(sys.argv[1], 'w').write(f'{head}{BEGIN}\n{all_tables()}{END}{tail}')
    else:
        print(all_tables())
