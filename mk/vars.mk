# Checks of user variables, done by Make before any recipe runs a shell. Recipes never paste a
# user variable into a shell string: the variables are exported and recipes read "$$NAME".
# Values given on the command line or in the environment are recursive in Make, so that a
# "$(shell ...)" inside one would run when it is referenced: take each user variable literally.
literal = $(if $(filter command line environment,$(origin $(1))),$(eval override $(1) := \
  $$(value $(1))))
$(foreach v,PROFILE SEED EPISODES CALIBRATION ID FROM REPLACE JOBS,$(call literal,$(v)))

empty :=
space := $(empty) $(empty)
comma := ,
_word_chars := a b c d e f g h i j k l m n o p q r s t u v w x y z \
  A B C D E F G H I J K L M N O P Q R S T U V W X Y Z 0 1 2 3 4 5 6 7 8 9 _ - .
_path_chars := $(_word_chars) / + @ ~ =
# $(call _drop,TEXT,CHARS): TEXT without any of CHARS (what is left is not allowed)
_drop = $(if $(2),$(call _drop,$(subst $(firstword $(2)),,$(1)),$(wordlist 2,$(words $(2)),$(2))),$(1))
_visible = $(subst $(space),?,$(1))
# $(call check_word,NAME,VALUE): letters, digits, _ - . only (ids, seeds), not starting with
# '-'; else one line, exit 2
check_word = $(if $(call _drop,$(call _visible,$(2)),$(_word_chars)),$(error $(1)=$(2): \
  expected letters, digits, '_', '-' or '.' only))$(call check_dash,$(1),$(2),)
# $(call check_path,NAME,VALUE): a path without spaces, quotes or shell characters, not
# starting with '-' (a tool would take it for an option)
check_path = $(if $(call _drop,$(call _visible,$(2)),$(_path_chars)),$(error $(1)=$(2): \
  expected a path of letters, digits and _ - . / + @ ~ = only))$(call check_dash,$(1),$(2),path)
# $(call check_dash,NAME,VALUE[,path]): VALUE does not start with '-' (a tool would take it
# for an option); else one line, exit 2
check_dash = $(if $(filter -%,$(firstword $(2))),$(error $(1)=$(2): may not start with \
  '-'$(if $(3), (write ./$(2) for a relative path))))
# $(call safe_path,PATH): PATH as tools take it for a path, never for an option: a relative
# one gets ./ in front (find has no `--` before its starting points)
safe_path = $(if $(filter /%,$(1)),$(1),./$(1))
# Boolean variables: 1 or yes (true), 0, no or empty (false), in any case; else one line, exit 2.
# $(call bool,VALUE) is 1 when VALUE is true, empty otherwise.
_lower = $(subst Y,y,$(subst E,e,$(subst S,s,$(subst N,n,$(subst O,o,$(1))))))
check_bool = $(if $(filter-out 0 1 yes no,$(call _lower,$(call _visible,$(2)))),$(error \
  $(1)=$(2): expected 1, 0, yes or no))
bool = $(if $(filter 1 yes,$(call _lower,$(1))),1)
# List files ($(DERIVED)/*.list, run.json) say what stages read: the files of a folder with
# their sizes and times, the run's settings. Each is a prerequisite of those stages and the
# target of a recipe that writes it. When Make reads the makefiles it only compares a list
# with the text it should hold (ifneq), and where they differ gives it the prerequisite FORCE;
# its recipe then writes the text to a temporary file that replaces the list only when it
# differs. So nothing is written while the makefiles are read: `make -n` and a refused make
# write nothing. The recipe is two lines, `+$(if $(touching),$(call write_list,CMD))` and
# `$(call write_list,CMD)`: under `make -t` the first writes the list (a touched list would
# keep its old text); otherwise it is empty and the second writes it (or, under -n, is shown).
# $(call write_list,CMD): the output of the shell command CMD into $@, when it differs
write_list = mkdir -p $(@D) && { $(1); } > $@.tmp && { cmp -s $@.tmp $@ && rm -f $@.tmp || \
  mv -f $@.tmp $@; }
touching = $(if $(findstring n,$(_mflags)),,$(findstring t,$(_mflags)))
_mflags = $(firstword -$(MAKEFLAGS))
.PHONY: FORCE
FORCE:

# Notices (stages skipped, and why) are kept as one word each: $(call notice,TEXT)
notice = $(subst $(space),^,$(strip $(1)))
notice_text = $(subst ^,$(space),$(1))
# $(call shell_quote,TEXT): TEXT as one single-quoted shell word
shell_quote = '$(subst ','\'',$(1))'

export PROFILE SEED

define newline


endef
