"""The docs stay true to the code: generated pages current, links resolving, no history.

README.md and doc/ are read as a user reads them: every relative link (and its #anchor)
resolves, every test a page names exists, every tool it names is installed, the README's
figures are rows of a generated page, and no page tells the project's history (that is
CHANGELOG.rst's).
"""

import glob
import os
import re
from typing import Dict, List, Set

import pytest

from uwmanip_control.study import reference_docs

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
PAGES = [os.path.join(ROOT, 'README.md')] + sorted(glob.glob(os.path.join(ROOT, 'doc', '*.md')))
PAGE_IDS = [os.path.relpath(p, ROOT) for p in PAGES]
LINK = re.compile(r'\]\(([^)\s]+)\)')
# Phrases that tell what the project did before: CHANGELOG.rst's, never a page's.
HISTORY = [r'shipped before', r'\b(set|sets|one|search) before (that|it|them|those)\b',
           r'\bbefore (that|those)\b', r'\bthe previous\b',
           r'\bprevious release', r'\bthis release\b', r'\bearlier (release|session|set|sets|'
           r'search|run|runs|review|version)', r'\bused to\b', r'\bno longer\b',
           r'\bnow (requires|searches|takes|has|is|uses)\b', r'\bwas (shipped|replaced|removed)',
           r'\bwent from\b', r'\bfell from\b', r'\b(last|this|previous) session\b',
           r'\bbefore the (change|fix|rework|preview|margin|supervision)']


def _text(path: str) -> str:
    return open(path, encoding='utf-8').read()


def slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    s = heading.strip().lower().replace('`', '')
    s = re.sub(r'[^\w\- ]', '', s)
    return s.replace(' ', '-')


def anchors(path: str) -> Set[str]:
    out = set()
    in_code = False
    for line in _text(path).split('\n'):
        if line.startswith('```'):
            in_code = not in_code
        elif not in_code and line.startswith('#'):
            out.add(slug(line.lstrip('#')))
    return out


def _links(path: str) -> List[str]:
    text = re.sub(r'```.*?```', '', _text(path), flags=re.S)
    return [m for m in LINK.findall(text) if not re.match(r'[a-z]+://', m)]


def test_the_generated_pages_are_what_uwmanip_docs_writes():
    for path, text in reference_docs.pages(ROOT).items():
        assert _text(path) == text, (f'{os.path.relpath(path, ROOT)} is stale: run '
                                     '`uwmanip-docs` (see doc/development.md)')


def test_every_recorded_result_names_its_command_machine_and_date():
    import json
    for recipe in reference_docs.RECIPES:
        doc = json.load(open(os.path.join(ROOT, 'doc', 'results', f'{recipe.name}.json')))
        assert doc['command'] == ' '.join(recipe.command)
        assert doc['machine'] and re.fullmatch(r'\d{4}-\d\d-\d\d', doc['date'])
        assert f'`{doc["command"]}` ({doc["machine"]}, {doc["date"]})' in \
            _text(os.path.join(ROOT, 'doc', 'results.md'))


@pytest.mark.parametrize('page', PAGE_IDS)
def test_every_relative_link_resolves(page):
    path = os.path.join(ROOT, page)
    for link in _links(path):
        target, _, anchor = link.partition('#')
        full = os.path.normpath(os.path.join(os.path.dirname(path), target)) if target \
            else path
        assert os.path.exists(full), f'{page}: {link} does not exist'
        if anchor and full.endswith('.md'):
            assert anchor in anchors(full), f'{page}: {link}: no heading #{anchor}'


@pytest.mark.parametrize('page', PAGE_IDS)
def test_no_page_carries_history(page):
    text = _text(os.path.join(ROOT, page))
    found = [m.group(0) for pattern in HISTORY for m in re.finditer(pattern, text, re.I)]
    assert not found, f'{page} tells history (CHANGELOG.rst holds it): {found}'


def _test_names() -> Set[str]:
    names = set()
    for path in glob.glob(os.path.join(ROOT, 'test', 'test_*.py')):
        names.update(re.findall(r'^def (test_\w+)', _text(path), re.M))
    return names


@pytest.mark.parametrize('page', PAGE_IDS)
def test_every_test_a_page_names_exists(page):
    named = set(re.findall(r'`(test_\w+)(?:\[[^\]`]*\])?`', _text(os.path.join(ROOT, page))))
    missing = sorted(named - _test_names())
    assert not missing, f'{page} names tests that do not exist: {missing}'


def _console_scripts() -> Dict[str, str]:
    text = _text(os.path.join(ROOT, 'setup.py'))
    return dict(re.findall(r"'(uwmanip-[a-z]+) = ([\w.]+):main'", text))


@pytest.mark.parametrize('page', PAGE_IDS)
def test_every_tool_a_page_names_is_installed(page):
    named = set(re.findall(r'\b(uwmanip-[a-z]+)\b', _text(os.path.join(ROOT, page))))
    named -= {'uwmanip-maintainers', 'uwmanip-mock'}  # an address and the mock's hardware_id
    assert named <= set(_console_scripts()), sorted(named - set(_console_scripts()))


def test_the_readme_is_short_and_leads_with_what_it_is_and_the_two_commands():
    text = _text(os.path.join(ROOT, 'README.md'))
    lines = text.split('\n')
    assert len(lines) <= 200, len(lines)
    head = '\n'.join(lines[:60])
    assert 'bash .ci/demo' in head and 'bash .ci/test' in head
    ci = _text(os.path.join(ROOT, '.ci', 'run'))
    assert 'bash .ci/test' in ci and 'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST' in ci
    assert 'ROS_DOMAIN_ID' in ci
    for page in PAGES[1:]:
        assert os.path.relpath(page, ROOT) in text, f'the README maps no {page}'


def test_every_figure_in_the_readme_is_a_row_of_a_generated_page():
    readme = _text(os.path.join(ROOT, 'README.md'))
    results = _text(os.path.join(ROOT, 'doc', 'results.md'))
    rows = [line for line in readme.split('\n')
            if line.startswith('|') and re.search(r'\d\.\d', line)]
    assert rows
    for row in rows:
        assert row in results, f'the README row is not in doc/results.md: {row}'


def test_every_config_file_is_documented():
    text = ''.join(_text(p) for p in PAGES)
    for name in os.listdir(os.path.join(ROOT, 'config')):
        assert name in text, name
