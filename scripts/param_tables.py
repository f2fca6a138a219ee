"""Print the README's parameter tables from lcbf_core.params (the one declaration)."""
from lcbf_core.params import SECTIONS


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


if __name__ == '__main__':
    for section in SECTIONS:
        print(f'### {section}\n\n{table(section)}\n')
