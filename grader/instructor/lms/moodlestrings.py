"""The strings of Moodle's grading worksheet, per language, from Moodle's language packs.

What :mod:`.worksheet` reads comes from Moodle's own code (moodle/moodle
mod/assign/gradingtable.php, downloading): the header is ``get_string('recordid', 'assign')``,
``get_string('fullname')`` and the identity fields (``email``), ``status``, ``submissionteam``
(group submissions), ``grade`` (``gradenoun`` since 3.11), ``maxgrade`` or ``scale``,
``markingworkflowstate`` (marking workflow), ``gradecanbechanged``, ``lastmodifiedsubmission``,
each submission plugin's name (online text: ``get_string('onlinetext',
'assignsubmission_onlinetext')``), ``lastmodifiedgrade`` and each feedback plugin's editor field
(``get_string('pluginname', 'assignfeedback_comments')``). A row's identifier is
``get_string('hiddenuser', 'assign')`` followed by the participant number (``col_recordid``),
"Grade can be changed" is ``get_string('yes')`` or ``get_string('no')``
(``col_gradecanbechanged``), and the Status cell ends with ``get_string('userextensiondate',
'assign', userdate(extensionduedate))`` when the student has an extension (``col_status``: the
parts joined by " - ").

Every string below is copied from the packs as kept in projectestac/moodle-langpacks (AMOS's
packs, one commit per update; each file names its branch, ``branch 'MOODLE_31_STABLE'`` up to
2020, ``version '4.5'`` since), read at its commit 6340d351fc: each comment names the file, the
string's key, and the first and last branch whose file has that text. English is also
moodle/moodle's own lang/en files (``hiddenuser`` there is ``'Participant '``, with the space the
packs trim). Where a pack lacks a string, Moodle shows the English one, and the comment says so;
no string here was translated by us.

Two things the packs show that guessing got wrong: the Japanese pack's Yes and No
(lang/ja/moodle.php ``yes``/``no``) are ``Yes`` and ``No`` in every branch, never はい/いいえ, and
its identifier is ``参加者`` with no space (``参加者1234``).
"""

from __future__ import annotations

STRINGS: dict[str, dict[str, tuple[str, ...]]] = {
    'en': {
        # en/assign.php ['recordid']: MOODLE_28_STABLE to 4.5
        'identifier': ('Identifier',),
        # en/moodle.php ['fullname']: MOODLE_28_STABLE to 4.5
        'fullname': ('Full name',),
        # en/moodle.php ['email']: MOODLE_28_STABLE to 4.5
        'email': ('Email address',),
        # en/assign.php ['status']: MOODLE_28_STABLE to 4.5
        'status': ('Status',),
        # en/assign.php ['submissionteam']: MOODLE_28_STABLE to 4.5
        'group': ('Group',),
        # en/moodle.php ['grade']: MOODLE_28_STABLE to 4.1
        # en/moodle.php ['gradenoun']: 3.11 to 4.5
        'grade': ('Grade',),
        # en/assign.php ['maxgrade']: MOODLE_28_STABLE to 4.4
        # en/assign.php ['maxgrade']: 4.4 to 4.5
        'maxgrade': ('Maximum Grade', 'Maximum grade'),
        # en/assign.php ['scale']: MOODLE_28_STABLE to 4.5
        'scale': ('Scale',),
        # en/assign.php ['markingworkflowstate']: MOODLE_28_STABLE to 4.5
        'workflow': ('Marking workflow state',),
        # en/assign.php ['gradecanbechanged']: MOODLE_28_STABLE to 4.5
        'canchange': ('Grade can be changed',),
        # en/assign.php ['lastmodifiedsubmission']: MOODLE_28_STABLE to 4.5
        'submitted': ('Last modified (submission)',),
        # en/assignsubmission_onlinetext.php ['onlinetext']: MOODLE_28_STABLE to 4.5
        'onlinetext': ('Online text',),
        # en/assign.php ['lastmodifiedgrade']: MOODLE_28_STABLE to 4.5
        'modified': ('Last modified (grade)',),
        # en/assignfeedback_comments.php ['pluginname']: MOODLE_28_STABLE to 4.5
        'feedback': ('Feedback comments',),
        # en/assign.php ['hiddenuser']: MOODLE_28_STABLE to 4.5
        'hiddenuser': ('Participant',),
        # en/moodle.php ['yes']: MOODLE_28_STABLE to 4.5
        'yes': ('Yes',),
        # en/moodle.php ['no']: MOODLE_28_STABLE to 4.5
        'no': ('No',),
        # en/assign.php ['userextensiondate']: MOODLE_28_STABLE to 4.5
        'extension': ('Extension granted until: {$a}',),
    },
    'ja': {
        # ja/assign.php ['recordid']: MOODLE_28_STABLE to 4.5
        'identifier': ('ID',),
        # ja/moodle.php ['fullname']: MOODLE_28_STABLE to MOODLE_30_STABLE
        # ja/moodle.php ['fullname']: MOODLE_31_STABLE to 4.5
        'fullname': ('名称', 'フルネーム'),
        # ja/moodle.php ['email']: MOODLE_28_STABLE to 4.5
        'email': ('メールアドレス',),
        # ja/assign.php ['status']: MOODLE_28_STABLE to MOODLE_31_STABLE
        # ja/assign.php ['status']: MOODLE_31_STABLE to 4.5
        'status': ('状態', 'ステータス'),
        # ja/assign.php ['submissionteam']: MOODLE_28_STABLE to 4.5
        'group': ('グループ',),
        # ja/moodle.php ['grade']: MOODLE_28_STABLE to 4.1
        # ja/moodle.php ['gradenoun']: 3.11 to 4.5
        'grade': ('評点',),
        # ja/assign.php ['maxgrade']: MOODLE_28_STABLE to 4.5
        'maxgrade': ('最大評点',),
        # ja/assign.php ['scale']: MOODLE_28_STABLE to 4.5
        'scale': ('評価尺度',),
        # ja/assign.php ['markingworkflowstate']: MOODLE_28_STABLE to MOODLE_31_STABLE
        # ja/assign.php ['markingworkflowstate']: MOODLE_31_STABLE to 4.5
        'workflow': ('採点ワークフロー状態', '採点ワークフローステータス'),
        # ja/assign.php ['gradecanbechanged']: MOODLE_28_STABLE to 4.5
        'canchange': ('評点変更可',),
        # ja/assign.php ['lastmodifiedsubmission']: MOODLE_28_STABLE to 4.5
        'submitted': ('最終更新日時 (提出)',),
        # ja/assignsubmission_onlinetext.php ['onlinetext']: MOODLE_28_STABLE to 4.5
        'onlinetext': ('オンラインテキスト',),
        # ja/assign.php ['lastmodifiedgrade']: MOODLE_28_STABLE to 4.5
        'modified': ('最終更新日時 (評定)',),
        # ja/assignfeedback_comments.php ['pluginname']: MOODLE_28_STABLE to 4.5
        'feedback': ('フィードバックコメント',),
        # ja/assign.php ['hiddenuser']: MOODLE_28_STABLE to 4.5
        'hiddenuser': ('参加者',),
        # ja/moodle.php ['yes']: MOODLE_28_STABLE to 4.5
        'yes': ('Yes',),
        # ja/moodle.php ['no']: MOODLE_28_STABLE to 4.5
        'no': ('No',),
        # ja/assign.php ['userextensiondate']: MOODLE_28_STABLE to 4.5
        'extension': ('次の日時まで延長が許可されました: {$a}',),
    },
    'de': {
        # de/assign.php ['recordid']: MOODLE_28_STABLE to 4.5
        'identifier': ('ID',),
        # de/moodle.php ['fullname']: MOODLE_28_STABLE to 4.5
        'fullname': ('Vollständiger Name',),
        # de/moodle.php ['email']: MOODLE_28_STABLE to 4.5
        'email': ('E-Mail-Adresse',),
        # de/assign.php ['status']: MOODLE_28_STABLE to 4.5
        'status': ('Status',),
        # de/assign.php ['submissionteam']: MOODLE_28_STABLE to 4.5
        'group': ('Gruppe',),
        # de/moodle.php ['grade']: MOODLE_28_STABLE to 4.1
        # de/moodle.php ['gradenoun']: 3.11 to 4.5
        'grade': ('Bewertung',),
        # de/assign.php ['maxgrade']: MOODLE_28_STABLE to 4.5
        'maxgrade': ('Bestwertung',),
        # de/assign.php ['scale']: MOODLE_28_STABLE to 4.5
        'scale': ('Skala',),
        # de/assign.php ['markingworkflowstate']: MOODLE_28_STABLE to 4.5
        'workflow': ('Status des Bewertungsworkflows',),
        # de/assign.php ['gradecanbechanged']: MOODLE_28_STABLE to 4.5
        'canchange': ('Bewertung kann geändert werden',),
        # de/assign.php ['lastmodifiedsubmission']: MOODLE_28_STABLE to 4.5
        'submitted': ('Zuletzt geändert (Abgabe)',),
        # de/assignsubmission_onlinetext.php ['onlinetext']: MOODLE_28_STABLE to 4.5
        'onlinetext': ('Texteingabe online',),
        # de/assign.php ['lastmodifiedgrade']: MOODLE_28_STABLE to 4.5
        'modified': ('Zuletzt geändert (Bewertung)',),
        # de/assignfeedback_comments.php ['pluginname']: MOODLE_28_STABLE to 4.5
        'feedback': ('Feedback als Kommentar',),
        # de/assign.php ['hiddenuser']: MOODLE_28_STABLE to 4.5
        'hiddenuser': ('Teilnehmer/in',),
        # de/moodle.php ['yes']: MOODLE_28_STABLE to 4.5
        'yes': ('Ja',),
        # de/moodle.php ['no']: MOODLE_28_STABLE to 4.5
        'no': ('Nein',),
        # de/assign.php ['userextensiondate']: MOODLE_28_STABLE to MOODLE_30_STABLE
        # de/assign.php ['userextensiondate']: MOODLE_31_STABLE to 4.5
        'extension': ('Erweiterung der Abgabe möglich bis: {$a}', 'Verlängertes Abgabeende bis: {$a}'),
    },
    'es': {
        # es/assign.php ['recordid']: MOODLE_28_STABLE to 4.5
        'identifier': ('Identificador',),
        # es/moodle.php ['fullname']: MOODLE_28_STABLE to 4.5
        'fullname': ('Nombre completo',),
        # es/moodle.php ['email']: MOODLE_28_STABLE to 4.5
        'email': ('Dirección de correo',),
        # es/assign.php ['status']: MOODLE_28_STABLE to 4.5
        'status': ('Estado',),
        # es/assign.php ['submissionteam']: MOODLE_28_STABLE to 4.5
        'group': ('Grupo',),
        # es/moodle.php ['grade']: MOODLE_28_STABLE to 4.1
        # es/moodle.php ['gradenoun']: 3.11 to 4.5
        'grade': ('Calificación',),
        # es/assign.php ['maxgrade']: MOODLE_28_STABLE to 4.5
        'maxgrade': ('Calificación máxima',),
        # es/assign.php ['scale']: MOODLE_28_STABLE to 4.5
        'scale': ('Escala',),
        # es/assign.php ['markingworkflowstate']: MOODLE_28_STABLE to MOODLE_32_STABLE
        # es/assign.php ['markingworkflowstate']: MOODLE_32_STABLE to 4.5
        'workflow': ('Estado del workflow de marcas', 'Estado del workflow (flujo de trabajo) de calificaciones'),
        # es/assign.php ['gradecanbechanged']: MOODLE_28_STABLE to 4.5
        'canchange': ('La calificación puede ser cambiada',),
        # es/assign.php ['lastmodifiedsubmission']: MOODLE_28_STABLE to 4.5
        'submitted': ('Última modificación (entrega)',),
        # es/assignsubmission_onlinetext.php ['onlinetext']: MOODLE_28_STABLE to 4.5
        'onlinetext': ('Texto en línea',),
        # es/assign.php ['lastmodifiedgrade']: MOODLE_28_STABLE to 4.5
        'modified': ('Última modificación (calificación)',),
        # es/assignfeedback_comments.php ['pluginname']: MOODLE_28_STABLE to 4.5
        'feedback': ('Comentarios de retroalimentación',),
        # es/assign.php ['hiddenuser']: MOODLE_28_STABLE to 4.5
        'hiddenuser': ('Participante',),
        # es/moodle.php ['yes']: MOODLE_28_STABLE to 4.5
        'yes': ('Sí',),
        # es/moodle.php ['no']: MOODLE_28_STABLE to 4.5
        'no': ('No',),
        # es/assign.php ['userextensiondate']: MOODLE_28_STABLE to 4.5
        'extension': ('Plazo ampliado hasta: {$a}',),
    },
    'fr': {
        # fr/assign.php ['recordid']: MOODLE_28_STABLE to 4.5
        'identifier': ('Identifiant',),
        # fr/moodle.php ['fullname']: MOODLE_28_STABLE to 4.5
        'fullname': ('Nom complet',),
        # fr/moodle.php ['email']: MOODLE_28_STABLE to 4.5
        'email': ('Adresse de courriel',),
        # fr/assign.php ['status']: MOODLE_28_STABLE to 4.5
        'status': ('Statut',),
        # fr/assign.php ['submissionteam']: MOODLE_28_STABLE to 4.5
        'group': ('Groupe',),
        # fr/moodle.php ['grade']: MOODLE_28_STABLE to 4.1
        # fr/moodle.php ['gradenoun']: 3.11 to 4.5
        'grade': ('Note',),
        # fr/assign.php ['maxgrade']: MOODLE_28_STABLE to 4.5
        'maxgrade': ('Note maximale',),
        # fr/assign.php ['scale']: MOODLE_28_STABLE to 4.5
        'scale': ('Barème',),
        # fr/assign.php ['markingworkflowstate']: MOODLE_28_STABLE to 4.1
        # fr/assign.php ['markingworkflowstate']: 4.1 to 4.5
        'workflow': ("Statut du flux d'évaluation", 'Statut du flux d’évaluation'),
        # fr/assign.php ['gradecanbechanged']: MOODLE_28_STABLE to 4.5
        'canchange': ('La note peut être modifiée',),
        # fr/assign.php ['lastmodifiedsubmission']: MOODLE_28_STABLE to 4.5
        'submitted': ('Dernière modification (travail remis)',),
        # fr/assignsubmission_onlinetext.php ['onlinetext']: MOODLE_28_STABLE to 4.5
        'onlinetext': ('Texte en ligne',),
        # fr/assign.php ['lastmodifiedgrade']: MOODLE_28_STABLE to 4.5
        'modified': ('Dernière modification (note)',),
        # fr/assignfeedback_comments.php ['pluginname']: MOODLE_28_STABLE to 4.5
        'feedback': ('Feedback par commentaires',),
        # fr/assign.php ['hiddenuser']: MOODLE_28_STABLE to 4.5
        'hiddenuser': ('Participant',),
        # fr/moodle.php ['yes']: MOODLE_28_STABLE to 4.5
        'yes': ('Oui',),
        # fr/moodle.php ['no']: MOODLE_28_STABLE to 4.5
        'no': ('Non',),
        # fr/assign.php ['userextensiondate']: MOODLE_28_STABLE to MOODLE_36_STABLE
        # fr/assign.php ['userextensiondate']: MOODLE_36_STABLE to 4.1
        # fr/assign.php ['userextensiondate']: 4.1 to 4.5
        'extension': (
            "Prolongation accordée jusqu'au&nbsp;: {$a}",
            "Prolongation accordée jusqu'au\xa0: {$a}",
            'Prolongation accordée jusqu’au\xa0: {$a}',
        ),
    },
    'it': {
        # it/assign.php ['recordid']: MOODLE_28_STABLE to 4.5
        'identifier': ('Identificativo',),
        # it/moodle.php ['fullname']: MOODLE_28_STABLE to 4.5
        'fullname': ('Nome',),
        # it/moodle.php ['email']: MOODLE_28_STABLE to 4.5
        'email': ('Indirizzo email',),
        # it/assign.php ['status']: MOODLE_28_STABLE to 4.5
        'status': ('Stato',),
        # it/assign.php ['submissionteam']: MOODLE_28_STABLE to 4.5
        'group': ('Gruppo',),
        # it/moodle.php ['grade']: MOODLE_28_STABLE to 4.1
        # it/moodle.php ['gradenoun']: 3.11 to 4.5
        'grade': ('Valutazione',),
        # it/assign.php ['maxgrade']: MOODLE_28_STABLE to 4.5
        'maxgrade': ('Valutazione massima',),
        # it/assign.php ['scale']: MOODLE_28_STABLE to 4.5
        'scale': ('Scala',),
        # it/assign.php ['markingworkflowstate']: MOODLE_28_STABLE to 4.5
        'workflow': ('Stato del flusso di lavoro della valutazione',),
        # it/assign.php ['gradecanbechanged']: MOODLE_28_STABLE to 4.5
        'canchange': ('La valutazione può essere cambiata',),
        # it/assign.php ['lastmodifiedsubmission']: MOODLE_28_STABLE to 4.5
        'submitted': ('Ultima modifica (consegna)',),
        # it/assignsubmission_onlinetext.php ['onlinetext']: MOODLE_28_STABLE to 4.5
        'onlinetext': ('Testo online',),
        # it/assign.php ['lastmodifiedgrade']: MOODLE_28_STABLE to 4.5
        'modified': ('Ultima modifica (valutazione)',),
        # it/assignfeedback_comments.php ['pluginname']: MOODLE_28_STABLE to 4.5
        'feedback': ('Commenti',),
        # it/assign.php ['hiddenuser']: MOODLE_28_STABLE to 4.5
        'hiddenuser': ('Partecipante',),
        # it/moodle.php ['yes']: MOODLE_28_STABLE to 4.5
        'yes': ('Sì',),
        # it/moodle.php ['no']: MOODLE_28_STABLE to 4.5
        'no': ('No',),
        # it/assign.php ['userextensiondate']: MOODLE_28_STABLE to 4.5
        'extension': ('Proroga concessa fino a: {$a}',),
    },
    'ko': {
        # ko/assign.php ['recordid']: MOODLE_28_STABLE to 4.5
        'identifier': ('식별자',),
        # ko/moodle.php ['fullname']: MOODLE_28_STABLE to 4.5
        'fullname': ('전체 이름',),
        # ko/moodle.php ['email']: MOODLE_28_STABLE to 4.5
        'email': ('이메일 주소',),
        # ko/assign.php ['status']: MOODLE_28_STABLE to 4.5
        'status': ('상태',),
        # ko/assign.php ['submissionteam']: MOODLE_28_STABLE to 3.8
        # ko/assign.php ['submissionteam']: 3.11 to 4.5
        'group': ('모둠', '그룹'),
        # ko/moodle.php ['grade']: MOODLE_28_STABLE to 4.1
        # ko/moodle.php ['gradenoun']: 3.11 to 4.5
        'grade': ('성적',),
        # ko/assign.php ['maxgrade']: MOODLE_28_STABLE to 4.5
        'maxgrade': ('최대 성적',),
        # ko/assign.php ['scale']: MOODLE_28_STABLE to 4.5
        'scale': ('척도',),
        # ko/assign.php ['markingworkflowstate']: MOODLE_38_STABLE to 4.5
        'workflow': ('표시 진행 상태',),
        # canchange: not in the pack: Moodle falls back to the parent language's string, en's
        # ko/assign.php ['lastmodifiedsubmission']: MOODLE_28_STABLE to 4.5
        'submitted': ('마지막 수정됨(제출)',),
        # ko/assignsubmission_onlinetext.php ['onlinetext']: MOODLE_28_STABLE to 4.5
        'onlinetext': ('온라인 텍스트',),
        # ko/assign.php ['lastmodifiedgrade']: MOODLE_28_STABLE to 4.5
        'modified': ('마지막 수정됨(성적)',),
        # ko/assignfeedback_comments.php ['pluginname']: MOODLE_28_STABLE to 4.5
        'feedback': ('피드백 코멘트',),
        # ko/assign.php ['hiddenuser']: MOODLE_28_STABLE to 4.5
        'hiddenuser': ('참가자',),
        # ko/moodle.php ['yes']: MOODLE_28_STABLE to 4.5
        'yes': ('예',),
        # ko/moodle.php ['no']: MOODLE_28_STABLE to 4.5
        'no': ('아니오',),
        # ko/assign.php ['userextensiondate']: MOODLE_28_STABLE to 4.5
        'extension': ('{$a} 까지 연장되었습니다.',),
    },
    'nl': {
        # nl/assign.php ['recordid']: MOODLE_28_STABLE to 4.5
        'identifier': ('Identificatie',),
        # nl/moodle.php ['fullname']: MOODLE_28_STABLE to 4.5
        'fullname': ('Volledige naam',),
        # nl/moodle.php ['email']: MOODLE_28_STABLE to 4.5
        'email': ('E-mailadres',),
        # nl/assign.php ['status']: MOODLE_28_STABLE to 4.5
        'status': ('Status',),
        # nl/assign.php ['submissionteam']: MOODLE_28_STABLE to 4.5
        'group': ('Groep',),
        # nl/moodle.php ['grade']: MOODLE_28_STABLE to 4.1
        # nl/moodle.php ['gradenoun']: 3.11 to 4.5
        'grade': ('Cijfer',),
        # nl/assign.php ['maxgrade']: MOODLE_28_STABLE to 4.5
        'maxgrade': ('Maximaal cijfer',),
        # nl/assign.php ['scale']: MOODLE_28_STABLE to 4.5
        'scale': ('Schaal',),
        # nl/assign.php ['markingworkflowstate']: MOODLE_28_STABLE to 4.5
        'workflow': ('Status van de beoordelings-workflow',),
        # nl/assign.php ['gradecanbechanged']: MOODLE_28_STABLE to 4.5
        'canchange': ('Het cijfer kan gewijzigd worden',),
        # nl/assign.php ['lastmodifiedsubmission']: MOODLE_28_STABLE to 4.5
        'submitted': ('Laatst gewijzigd (inzending)',),
        # nl/assignsubmission_onlinetext.php ['onlinetext']: MOODLE_28_STABLE to 4.5
        'onlinetext': ('Online tekst',),
        # nl/assign.php ['lastmodifiedgrade']: MOODLE_28_STABLE to 4.5
        'modified': ('Laatst gewijzigd (beoordeling)',),
        # nl/assignfeedback_comments.php ['pluginname']: MOODLE_28_STABLE to MOODLE_36_STABLE
        # nl/assignfeedback_comments.php ['pluginname']: MOODLE_36_STABLE to 4.5
        'feedback': ('Feedback', 'Feedback tekstvak'),
        # nl/assign.php ['hiddenuser']: MOODLE_28_STABLE to 4.5
        'hiddenuser': ('Deelnemer',),
        # nl/moodle.php ['yes']: MOODLE_28_STABLE to 4.5
        'yes': ('Ja',),
        # nl/moodle.php ['no']: MOODLE_28_STABLE to 4.5
        'no': ('Nee',),
        # nl/assign.php ['userextensiondate']: MOODLE_28_STABLE to 4.5
        'extension': ('Extra tijd gegeven tot: {$a}',),
    },
    'pt': {
        # pt/assign.php ['recordid']: MOODLE_28_STABLE to MOODLE_38_STABLE
        # pt/assign.php ['recordid']: MOODLE_38_STABLE to 4.5
        'identifier': ('Número de identificação', 'Identificador'),
        # pt/moodle.php ['fullname']: MOODLE_28_STABLE to 4.5
        'fullname': ('Nome completo',),
        # pt/moodle.php ['email']: MOODLE_28_STABLE to 4.4
        # pt/moodle.php ['email']: 4.4 to 4.5
        'email': ('Endereço de e-mail', 'E-mail'),
        # pt/assign.php ['status']: MOODLE_28_STABLE to 4.5
        'status': ('Estado',),
        # pt/assign.php ['submissionteam']: MOODLE_28_STABLE to 4.5
        'group': ('Grupo',),
        # pt/moodle.php ['grade']: MOODLE_28_STABLE to MOODLE_31_STABLE
        # pt/moodle.php ['grade']: MOODLE_31_STABLE to 4.1
        # pt/moodle.php ['gradenoun']: 3.11 to 4.5
        'grade': ('Nota', 'Avaliação'),
        # pt/assign.php ['maxgrade']: MOODLE_28_STABLE to MOODLE_38_STABLE
        # pt/assign.php ['maxgrade']: 3.8 to 4.5
        'maxgrade': ('Nota Máxima', 'Nota máxima'),
        # pt/assign.php ['scale']: MOODLE_28_STABLE to 4.5
        'scale': ('Escala',),
        # pt/assign.php ['markingworkflowstate']: MOODLE_28_STABLE to MOODLE_31_STABLE
        # pt/assign.php ['markingworkflowstate']: MOODLE_31_STABLE to 4.5
        'workflow': ('Estado do  processo de avaliação', 'Estado do processo de avaliação'),
        # pt/assign.php ['gradecanbechanged']: MOODLE_28_STABLE to 4.5
        'canchange': ('A nota pode ser alterada.',),
        # pt/assign.php ['lastmodifiedsubmission']: MOODLE_28_STABLE to 4.5
        'submitted': ('Última atualização (submissão)',),
        # pt/assignsubmission_onlinetext.php ['onlinetext']: MOODLE_28_STABLE to 4.5
        'onlinetext': ('Texto online',),
        # pt/assign.php ['lastmodifiedgrade']: MOODLE_28_STABLE to 4.5
        'modified': ('Última atualização (avaliação)',),
        # pt/assignfeedback_comments.php ['pluginname']: MOODLE_28_STABLE to 4.5
        'feedback': ('Comentários de feedback',),
        # pt/assign.php ['hiddenuser']: MOODLE_28_STABLE to 4.5
        'hiddenuser': ('Participante',),
        # pt/moodle.php ['yes']: MOODLE_28_STABLE to 4.5
        'yes': ('Sim',),
        # pt/moodle.php ['no']: MOODLE_28_STABLE to 4.5
        'no': ('Não',),
        # pt/assign.php ['userextensiondate']: MOODLE_28_STABLE to MOODLE_31_STABLE
        # pt/assign.php ['userextensiondate']: MOODLE_31_STABLE to 4.5
        'extension': ('Prazo prolongado até: {$a}', 'Prazo prolongado até {$a}'),
    },
    'ru': {
        # ru/assign.php ['recordid']: MOODLE_28_STABLE to 4.5
        'identifier': ('Идентификатор',),
        # ru/moodle.php ['fullname']: MOODLE_28_STABLE to 4.5
        'fullname': ('Полное имя',),
        # ru/moodle.php ['email']: MOODLE_28_STABLE to 4.5
        'email': ('Адрес электронной почты',),
        # ru/assign.php ['status']: MOODLE_28_STABLE to 4.5
        'status': ('Статус',),
        # ru/assign.php ['submissionteam']: MOODLE_28_STABLE to 4.5
        'group': ('Группы',),
        # ru/moodle.php ['grade']: MOODLE_28_STABLE to 4.1
        # ru/moodle.php ['gradenoun']: 3.11 to 4.5
        'grade': ('Оценка',),
        # ru/assign.php ['maxgrade']: MOODLE_28_STABLE to 4.5
        'maxgrade': ('Максимальная оценка',),
        # ru/assign.php ['scale']: MOODLE_28_STABLE to 4.5
        'scale': ('Шкала',),
        # ru/assign.php ['markingworkflowstate']: MOODLE_28_STABLE to 4.5
        'workflow': ('Этап процесса оценивания',),
        # ru/assign.php ['gradecanbechanged']: MOODLE_28_STABLE to 4.5
        'canchange': ('Оценка может быть изменена',),
        # ru/assign.php ['lastmodifiedsubmission']: MOODLE_28_STABLE to 4.5
        'submitted': ('Последнее изменение (ответ)',),
        # ru/assignsubmission_onlinetext.php ['onlinetext']: MOODLE_28_STABLE to 4.5
        'onlinetext': ('Ответ в виде текста',),
        # ru/assign.php ['lastmodifiedgrade']: MOODLE_28_STABLE to 4.5
        'modified': ('Последнее изменение (оценка)',),
        # ru/assignfeedback_comments.php ['pluginname']: MOODLE_28_STABLE to 4.5
        'feedback': ('Отзыв в виде комментария',),
        # ru/assign.php ['hiddenuser']: MOODLE_28_STABLE to 4.5
        'hiddenuser': ('Участник',),
        # ru/moodle.php ['yes']: MOODLE_28_STABLE to 4.5
        'yes': ('Да',),
        # ru/moodle.php ['no']: MOODLE_28_STABLE to 4.5
        'no': ('Нет',),
        # ru/assign.php ['userextensiondate']: MOODLE_28_STABLE to 4.5
        'extension': ('Продлено до: {$a}',),
    },
    'zh_cn': {
        # zh_cn/assign.php ['recordid']: MOODLE_28_STABLE to MOODLE_38_STABLE
        # zh_cn/assign.php ['recordid']: MOODLE_38_STABLE to 4.5
        'identifier': ('识别码', '标识符'),
        # zh_cn/moodle.php ['fullname']: MOODLE_28_STABLE to 4.5
        'fullname': ('全名',),
        # zh_cn/moodle.php ['email']: MOODLE_28_STABLE to MOODLE_38_STABLE
        # zh_cn/moodle.php ['email']: MOODLE_38_STABLE to 4.5
        'email': ('Email地址', '电子邮件地址'),
        # zh_cn/assign.php ['status']: MOODLE_28_STABLE to 4.5
        'status': ('状态',),
        # zh_cn/assign.php ['submissionteam']: MOODLE_28_STABLE to MOODLE_36_STABLE
        # zh_cn/assign.php ['submissionteam']: MOODLE_38_STABLE to 4.5
        'group': ('群组', '小组'),
        # zh_cn/moodle.php ['grade']: MOODLE_28_STABLE to 4.1
        # zh_cn/moodle.php ['gradenoun']: 3.11 to 4.5
        'grade': ('成绩',),
        # zh_cn/assign.php ['maxgrade']: MOODLE_28_STABLE to MOODLE_38_STABLE
        # zh_cn/assign.php ['maxgrade']: MOODLE_38_STABLE to 4.5
        'maxgrade': ('最高成绩', '最高分'),
        # zh_cn/assign.php ['scale']: MOODLE_28_STABLE to 4.5
        'scale': ('量表',),
        # zh_cn/assign.php ['markingworkflowstate']: MOODLE_28_STABLE to MOODLE_38_STABLE
        # zh_cn/assign.php ['markingworkflowstate']: MOODLE_38_STABLE to 4.5
        'workflow': ('评分工作流程状态', '批改工作流程状态'),
        # zh_cn/assign.php ['gradecanbechanged']: MOODLE_28_STABLE to 4.5
        'canchange': ('允许更改成绩',),
        # zh_cn/assign.php ['lastmodifiedsubmission']: MOODLE_28_STABLE to MOODLE_38_STABLE
        # zh_cn/assign.php ['lastmodifiedsubmission']: MOODLE_38_STABLE to 4.5
        'submitted': ('最后修改（学生）', '上次修改（作业）'),
        # zh_cn/assignsubmission_onlinetext.php ['onlinetext']: MOODLE_28_STABLE to 4.5
        'onlinetext': ('在线文本',),
        # zh_cn/assign.php ['lastmodifiedgrade']: MOODLE_28_STABLE to MOODLE_38_STABLE
        # zh_cn/assign.php ['lastmodifiedgrade']: MOODLE_38_STABLE to 4.5
        'modified': ('最后修改（教师）', '上次修改（评分）'),
        # zh_cn/assignfeedback_comments.php ['pluginname']: MOODLE_28_STABLE to MOODLE_36_STABLE
        # zh_cn/assignfeedback_comments.php ['pluginname']: MOODLE_38_STABLE to 4.5
        'feedback': ('评语反馈', '反馈意见'),
        # zh_cn/assign.php ['hiddenuser']: MOODLE_28_STABLE to MOODLE_38_STABLE
        # zh_cn/assign.php ['hiddenuser']: MOODLE_38_STABLE to 4.5
        'hiddenuser': ('参与者', '参与人'),
        # zh_cn/moodle.php ['yes']: MOODLE_28_STABLE to MOODLE_38_STABLE
        # zh_cn/moodle.php ['yes']: MOODLE_38_STABLE to 4.5
        'yes': ('是', '是的'),
        # zh_cn/moodle.php ['no']: MOODLE_28_STABLE to 4.5
        'no': ('否',),
        # zh_cn/assign.php ['userextensiondate']: MOODLE_28_STABLE to MOODLE_38_STABLE
        # zh_cn/assign.php ['userextensiondate']: MOODLE_38_STABLE to 4.5
        'extension': ('宽限提交日期到：{$a}', '延期到：{$a}'),
    },
}


def all_of(role: str) -> set[str]:
    """Every language's strings for ``role``."""
    return {v for strings in STRINGS.values() for v in strings.get(role, ())}
